"""The board's verdict alone: :func:`bench_verdict` computes, per encoder, only the metric the
encoder board predicts from, and the verdict on it.

The whole benchmark (:func:`~lidar_nav_envs.encoder_eval.run.bench_encoders`) measures every
metric; the verdict needs one. Here each encoder costs what that metric costs: its latents of
the splits the metric reads and its probe, timed per encoder in CPU-seconds
(``verdict_cpu_seconds``). What depends on the dataset only (the pole-blind baseline and its
probe, the agent probes' probe set) is computed once per call and timed apart
(``dataset_cpu_seconds``). Each metric is computed exactly as the whole benchmark computes it,
so the values are the same (tested).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lidar_nav_envs._runtime import machine_record
from lidar_nav_envs.board import BoardError, read_board
from lidar_nav_envs.board.metrics import BOARD_METRICS, BoardMetric
from lidar_nav_envs.board.records import Board
from lidar_nav_envs.board.verdict import board_summary, row_verdict, verdict_entry
from lidar_nav_envs.encoder_eval.agent_probes import score_agent_probes
from lidar_nav_envs.encoder_eval.errors import BenchmarkError
from lidar_nav_envs.encoder_eval.latents import DEFAULT_BATCH_SIZE, latent_activity
from lidar_nav_envs.encoder_eval.pole import POLE_INPUTS, pole_information
from lidar_nav_envs.encoder_eval.probe_set import DEFAULT_EPISODES, ProbeSet
from lidar_nav_envs.encoder_eval.probes import PROBE_TARGETS, probe_latents, probe_targets
from lidar_nav_envs.encoder_eval.report import jsonable
from lidar_nav_envs.encoder_eval.run import (
    PoleTruth,
    RunSettings,
    agent_probe_set,
    dataset_entry,
    encoder_entries,
    pole_probe_rng,
    pole_truth,
    reconstruct_test,
    reconstruction_entries,
    resolve_encoders,
    shared_precision,
    split_latents,
)
from lidar_nav_envs.encoder_eval.splits import Splits, load_splits, resolve_dataset
from lidar_nav_envs.encoders import Encoder
from lidar_nav_envs.io import write_json, write_text
from lidar_nav_envs.preprocessing import DEFAULT_IMAGE_CONFIG

VERDICT_FILES = ("verdict.md", "verdict.json")
"""What :func:`bench_verdict` writes into its output folder."""


def _board() -> Board:
    try:
        board = read_board()
    except BoardError as error:
        raise BenchmarkError(f"no encoder board to give a verdict: {error}") from error
    if board.predictor is None:
        raise BenchmarkError("the encoder board has no predictor yet (too few members)")
    return board


def _predicting_metric(board: Board, splits: Splits) -> BoardMetric:
    """The board's predicting metric, where the dataset is of the board's env."""
    env_id = splits.test.collection.get("env_id")
    if env_id != board.env_id:
        raise BenchmarkError(
            f"the encoder board is of {board.env_id}, the dataset {splits.folder} of {env_id}: "
            f"give a verdict on a {board.env_id} dataset (lidar-nav collect)"
        )
    return {m.name: m for m in BOARD_METRICS}[board.predictor.metric]


@dataclass(frozen=True, eq=False)
class DatasetPart:
    """What the predicting metric needs of the dataset alone, computed once per call: the
    pole metrics' inputs (pole probes, reconstruction) or the agent probes' probe set."""

    pole: PoleTruth | None = None
    probe_set: ProbeSet | None = None


def _metric_entries(
    metric: BoardMetric,
    encoder: Encoder,
    label: str,
    splits: Splits,
    settings: RunSettings,
    shared: DatasetPart,
) -> dict[str, Any]:
    """The row entries that hold ``metric``, computed as the whole benchmark does."""
    if metric.cost == "reconstruction":
        return reconstruction_entries(
            reconstruct_test(encoder, label, splits, settings, shared.pole)
        )
    if metric.cost == "agent probes":
        probes = score_agent_probes(
            encoder, label, shared.probe_set, seed=settings.seed, batch_size=settings.batch_size
        )
        return probes.entry()
    latents = split_latents(encoder, label, splits, None, settings)
    activity = {"latent_activity": latent_activity(latents["test"])}  # the verdict's check
    if metric.path[0] == "pole_information":
        information = pole_information(
            latents,
            shared.pole.baselines,
            {name: split.target_relative for name, split in splits.named()},
            kinds=(metric.path[1],),
            inputs=tuple(name for name in POLE_INPUTS if name != "latent"),
            baseline_scores=shared.pole.baseline_scores,
            rng=pole_probe_rng(settings.seed),
        )
        return {"pole_information": information.as_dict(), **activity}
    probes = probe_latents(latents, probe_targets(dict(splits.named())))
    return {**{target.key: probes[target.name].as_dict() for target in PROBE_TARGETS}, **activity}


def _dataset_part(
    metric: BoardMetric, splits: Splits, out: Path, *, seed: int, episodes: int, progress: bool
) -> DatasetPart:
    """What ``metric`` needs of the dataset alone, computed once.

    Raises:
        BenchmarkError: the dataset lacks it (an oracle, a target pole, a validation split).
    """
    if metric.cost == "agent probes":
        probe_set, note = agent_probe_set(
            splits, out, episodes=episodes, seed=seed, progress=progress
        )
        if probe_set is None:
            raise BenchmarkError(f"no verdict from {metric.name}: {note}")
        return DatasetPart(probe_set=probe_set)
    if metric.cost == "reconstruction":
        return DatasetPart(pole=pole_truth(splits, seed, kinds=()))
    if metric.path[0] != "pole_information":
        return DatasetPart()
    if splits.validation is None:
        raise BenchmarkError(
            f"no verdict from {metric.name}: its probes choose their settings on a validation "
            f"split, and {splits.folder} has none"
        )
    pole = pole_truth(splits, seed, kinds=(metric.path[1],))
    if pole is None:
        raise BenchmarkError(f"no verdict from {metric.name}: the dataset has no target pole")
    return DatasetPart(pole=pole)


def bench_verdict(
    dataset_folder: str | os.PathLike,
    encoders: Sequence[Any],
    out_dir: str | os.PathLike,
    *,
    max_scans: int | None = None,
    seed: int = 0,
    batch_size: int = DEFAULT_BATCH_SIZE,
    progress: bool = True,
    command: str | None = None,
    probe_episodes: int = DEFAULT_EPISODES,
) -> dict[str, Any]:
    """The encoder board's verdict on each encoder, computing only the board's predicting
    metric; writes ``verdict.json`` and ``verdict.md`` (atomically) into ``out_dir``.

    Args:
        dataset_folder: a folder made by ``lidar-nav collect`` (or a preset name) of the
            board's env, with train, validation and test splits.
        encoders: encoder specs or objects, as
            :func:`~lidar_nav_envs.encoder_eval.run.bench_encoders` takes them.
        out_dir: created if needed; ``verdict.md`` and ``verdict.json`` are written into it
            (and the agent probes' ``probe_set.npz``, where the metric is one of theirs).
        max_scans: at most this many scans per split (a seeded subset); default: the scans
            per split the board's metrics were measured with.
        seed: seeds the subsets and the probes, as in the whole benchmark.
        batch_size: scans per encoder call.
        progress: tqdm bars over the batches (on stderr).
        command: the command line, recorded in ``verdict.json``.
        probe_episodes: oracle episodes of the agent probes' probe set.

    Returns:
        The content of ``verdict.json``: ``metric`` (the board's predictor), ``dataset``,
        ``encoders`` (per encoder its name, input kind, latent size, the entries holding the
        metric, ``predicted_late_success``, ``predicted_interval``, ``verdict`` and
        ``verdict_cpu_seconds``), ``dataset_cpu_seconds``, ``board``, ``command``,
        ``machine``, ``files``.

    Raises:
        BenchmarkError: no board (or no predictor), a dataset of another env than the board's,
            or a dataset that lacks what the metric needs; as ``bench_encoders`` otherwise.
    """
    board = _board()
    if max_scans is None:
        max_scans = board.record.get("bench_max_scans")
    splits = load_splits(resolve_dataset(dataset_folder), max_scans, seed)
    metric = _predicting_metric(board, splits)
    resolved = resolve_encoders(encoders, splits)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = RunSettings(seed, batch_size, DEFAULT_IMAGE_CONFIG, progress, ())
    started = time.process_time()
    shared = _dataset_part(
        metric, splits, out, seed=seed, episodes=probe_episodes, progress=progress
    )
    dataset_seconds = time.process_time() - started
    rows = []
    for label, encoder in resolved:
        started = time.process_time()
        entries = _metric_entries(metric, encoder, label, splits, settings, shared)
        seconds = time.process_time() - started
        row = {**encoder_entries(encoder, label), **entries, "verdict_cpu_seconds": seconds}
        row.update(verdict_entry(row_verdict(row, board)))
        rows.append(row)
    files = {name.split(".")[1]: str(out / name) for name in VERDICT_FILES}
    results = jsonable(
        {
            "metric": metric.name,
            "metric_definition": metric.definition,
            "dataset": dataset_entry(splits, max_scans, seed),
            "encoders": rows,
            "dataset_cpu_seconds": dataset_seconds,
            "board": board_summary(board),
            "command": command,
            "machine": machine_record(precision=shared_precision(resolved)),
            "files": {"markdown": files["md"], "json": files["json"]},
        }
    )
    write_json(out / "verdict.json", results)
    write_text(out / "verdict.md", verdict_markdown(results))
    return results


def verdict_markdown(results: dict[str, Any]) -> str:
    """``verdict.md``: per encoder the metric, the prediction and what it cost."""
    board = results["board"]
    lines = [
        f"# Agent verdict from {results['metric']}",
        "",
        f"Encoder board: {board['members']} {board['env_id']} encoders, latent-only TD3, "
        f"{board['budget_steps']:,} steps x {len(board['seeds'])} seeds; learned pole-blind "
        f"control {board['control_late_success']:.2f}. {results['metric']}: "
        f"{results['metric_definition']}.",
        "",
        "| encoder | " + results["metric"] + " | predicted late success | 90 % interval | "
        "place | trust | CPU-s |",
        "|---|---:|---:|---|---|---|---:|",
    ]
    for row in results["encoders"]:
        verdict = row["verdict"]
        value = verdict["value"]
        predicted = row["predicted_late_success"]
        interval = row["predicted_interval"]
        lines.append(
            f"| {row['name']} | {'-' if value is None else format(value, '.3f')} | "
            f"{'-' if predicted is None else format(predicted, '.2f')} | "
            f"{'-' if interval is None else '[{:.2f}, {:.2f}]'.format(*interval)} | "
            f"{verdict['place']} | "
            f"{'trusted' if verdict['trusted'] else 'too wide to trust: ' + verdict['reason']} | "
            f"{row['verdict_cpu_seconds']:.1f} |"
        )
    lines += [
        "",
        f"CPU-seconds per encoder: its latents and its probe; once for the dataset: "
        f"{results['dataset_cpu_seconds']:.1f} (what the metric needs of the dataset alone).",
        "",
    ]
    return "\n".join(lines)


__all__ = ["VERDICT_FILES", "DatasetPart", "bench_verdict", "verdict_markdown"]
