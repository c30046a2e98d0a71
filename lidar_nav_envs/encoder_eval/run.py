"""The benchmark run: :func:`bench_encoders`, a sequence of named steps.

1. :func:`~lidar_nav_envs.encoder_eval.splits.load_splits`: the dataset's (capped) splits;
2. :func:`resolve_encoders`: label, import and check every encoder on two test scans;
3. :func:`~lidar_nav_envs.encoder_eval.rl_results.rl_lookup`: the RL results, where given;
   :func:`agent_probe_set`: the agent probes' probe set, built once (or reused from the output
   folder) where the dataset comes from a simulated room;
4. :func:`score_encoder`, per encoder: reconstruction metrics on test
   (:mod:`~lidar_nav_envs.encoder_eval.reconstruction`), latents of every split
   (:func:`split_latents`) and their probes (:mod:`~lidar_nav_envs.encoder_eval.probes`), the
   pole metrics where the dataset has a target pole (:func:`pole_truth`,
   :mod:`~lidar_nav_envs.encoder_eval.pole`), its RL entry, the agent probes
   (:mod:`~lidar_nav_envs.encoder_eval.agent_probes`) and what all that cost in CPU-seconds;
5. :func:`welch_rows`: Welch's t-test of every pair (:mod:`~lidar_nav_envs.encoder_eval.stats`);
6. :func:`~lidar_nav_envs.encoder_eval.figures.write_figures` and
   :func:`~lidar_nav_envs.encoder_eval.report.write_report`: the figures and the report.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs import seeds
from lidar_nav_envs._runtime import machine_record
from lidar_nav_envs._validation import check_integer
from lidar_nav_envs.board import BoardError, read_board
from lidar_nav_envs.board.verdict import board_summary, row_verdict, verdict_entry
from lidar_nav_envs.datasets import ScanDataset
from lidar_nav_envs.encoder_eval.agent_probes import (
    NO_AGENT_PROBES,
    probe_set_entry,
    score_agent_probes,
)
from lidar_nav_envs.encoder_eval.errors import EncoderError
from lidar_nav_envs.encoder_eval.figures import FIGURE_SCANS, FigureInputs, write_figures
from lidar_nav_envs.encoder_eval.latents import (
    DEFAULT_BATCH_SIZE,
    encode_dataset,
    latent_activity,
    latent_pipeline,
)
from lidar_nav_envs.encoder_eval.pole import (
    POLE_RADIUS_BY_ENV,
    PoleInformation,
    ProbeScore,
    pole_baseline_scores,
    pole_beams,
    pole_blind_features,
    pole_information,
)
from lidar_nav_envs.encoder_eval.probe_set import (
    DEFAULT_EPISODES,
    PROBE_SET_FILE,
    ProbeSet,
    ProbeSetConfig,
    probe_set_for,
)
from lidar_nav_envs.encoder_eval.probes import (
    PROBE_TARGETS,
    has_target,
    probe_latents,
    probe_targets,
)
from lidar_nav_envs.encoder_eval.reconstruction import (
    RECONSTRUCTION_METRICS,
    FloatArray,
    ReconstructionResult,
    reconstruction_metrics,
)
from lidar_nav_envs.encoder_eval.report import METRIC_DEFINITIONS, jsonable, write_report
from lidar_nav_envs.encoder_eval.rl_results import RLLookup, rl_lookup
from lidar_nav_envs.encoder_eval.splits import Splits, load_splits, resolve_dataset
from lidar_nav_envs.encoder_eval.stats import require_scipy, summarize, welch_t_test
from lidar_nav_envs.encoders import Encoder, encode_checked, resolve_encoder
from lidar_nav_envs.preprocessing import DEFAULT_IMAGE_CONFIG, OccupancyImageConfig
from lidar_nav_envs.registration import SIMULATED_ENV_IDS

# -- step 2: the encoders -----------------------------------------------------------------------


def _label(spec: Any, used: set[str]) -> str:
    if isinstance(spec, str):
        label = spec
    else:
        name = getattr(spec, "name", None)
        metadata = getattr(spec, "metadata", None)
        if not isinstance(name, str) and isinstance(metadata, Mapping):
            name = metadata.get("name")
        label = name if isinstance(name, str) and name else type(spec).__name__
    unique, count = label, 2
    while unique in used:
        unique, count = f"{label}#{count}", count + 1
    used.add(unique)
    return unique


def _resolve(spec: Any, label: str) -> Encoder:
    try:
        return resolve_encoder(spec)
    except KeyError as error:
        message = error.args[0] if error.args else str(error)
        raise KeyError(
            f"encoder {label!r}: {message} (or name one as 'package.module:attribute')"
        ) from error
    except (ValueError, TypeError, ImportError) as error:
        raise EncoderError(f"encoder {label!r}: {error}") from error


def _check_fit(encoder: Encoder, label: str, dataset: ScanDataset, folder: Path) -> None:
    lidar = dataset.lidar_config()
    kind = encoder.input_kind
    beams = getattr(encoder, "num_beams", None)
    if kind == "ranges" and beams is not None and int(beams) != lidar.num_beams:
        raise EncoderError(
            f"encoder {label!r} takes range scans of {beams} beams, but the dataset {folder} "
            f"has {lidar.num_beams}-beam scans; benchmark it on a dataset from its own lidar"
        )
    try:
        pipeline = latent_pipeline(encoder, lidar)
        encode_checked(pipeline.encoder, pipeline.inputs(dataset.ranges[:2]))
    except (ValueError, TypeError, RuntimeError) as error:
        raise EncoderError(
            f"encoder {label!r} (input {kind!r}) does not fit the dataset {folder} "
            f"({lidar.num_beams} beams): {error}"
        ) from error


def resolve_encoders(specs: Sequence[Any], splits: Splits) -> list[tuple[str, Encoder]]:
    """``(label, encoder)`` of every spec, each checked on two test scans.

    Strings label themselves; objects by their ``name`` attribute (or ``metadata["name"]``) or
    class name; a repeated label gets ``#2``, ``#3``.

    Raises:
        KeyError: an unknown bundled model name (the message lists the bundled models).
        EncoderError: an encoder cannot be imported or does not fit the dataset.
    """
    used: set[str] = set()
    labels = [_label(spec, used) for spec in specs]
    resolved = [(label, _resolve(spec, label)) for spec, label in zip(specs, labels, strict=True)]
    for label, encoder in resolved:
        _check_fit(encoder, label, splits.test, splits.folder)
    return resolved


# -- step 3: the agent probes' probe set ----------------------------------------------------------


def agent_probe_set(
    splits: Splits, folder: Path, *, episodes: int, seed: int, progress: bool
) -> tuple[ProbeSet | None, str | None]:
    """``(probe set, None)``: the oracle's states in the dataset's env with its lidar
    (:func:`~lidar_nav_envs.encoder_eval.probe_set.probe_set_for`: reused from ``folder`` when
    it holds one of this configuration); ``(None, why)`` for a dataset of recorded scans, where
    no oracle plays.

    Raises:
        BenchmarkError: ``folder`` holds a probe set of another configuration.
    """
    env_id = splits.test.collection.get("env_id")
    if env_id not in SIMULATED_ENV_IDS:
        return None, (
            f"agent probes skipped: the dataset's scans come from {env_id!r}, not a simulated "
            "room, so no expert plays in it"
        )
    config = ProbeSetConfig(
        env_id=env_id, episodes=episodes, seed=seed, lidar=splits.test.lidar_config()
    )
    return probe_set_for(folder, config, progress=progress), None


# -- step 4: one encoder -------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSettings:
    """The settings every encoder of one run is scored with (see :func:`bench_encoders`)."""

    seed: int
    batch_size: int
    image_config: OccupancyImageConfig
    progress: bool
    figure_scans: tuple[int, ...]


def figure_scans(test: ScanDataset, seed: int) -> tuple[int, ...]:
    """The test scans the figures show: :data:`FIGURE_SCANS` of them, seeded, in order."""
    rng = seeds.stream(seed, seeds.BENCHMARK_FIGURES)
    chosen = rng.choice(len(test), min(FIGURE_SCANS, len(test)), replace=False)
    return tuple(sorted(int(i) for i in chosen))


def split_latents(
    encoder: Encoder,
    label: str,
    splits: Splits,
    test_latents: np.ndarray | None,
    settings: RunSettings,
) -> dict[str, np.ndarray]:
    """``{split: posterior means}``: train (and validation) encoded here, test as measured
    (``test_latents``; encoded here too where ``None``)."""
    latents = {
        name: encode_dataset(
            encoder,
            split,
            batch_size=settings.batch_size,
            progress=settings.progress,
            label=label,
        )
        for name, split in splits.named()
        if name != "test" or test_latents is None
    }
    if test_latents is not None:
        latents["test"] = test_latents
    return latents


@dataclass(frozen=True, eq=False)
class EncoderScore:
    """One encoder's results: its ``results.json`` entry and its reconstruction on test."""

    entry: dict[str, Any]
    reconstruction: ReconstructionResult


@dataclass(frozen=True, eq=False)
class PoleTruth:
    """What the pole metrics know of the dataset's target pole (see :mod:`.pole`).

    Attributes:
        radius: the pole's (bounding) radius in metres.
        baselines: ``{split: pole-blind features}``; controls: the test split's control
            positions (``(N, 2)``, another scan's pole).
        baseline_scores: the baseline's pole probes (``{kind: ProbeScore}``), scored once.
    """

    radius: float
    baselines: Mapping[str, np.ndarray]
    controls: np.ndarray
    baseline_scores: Mapping[str, ProbeScore] | None = None


def pole_probe_rng(seed: int) -> np.random.Generator:
    """The pole probes' random stream of a run with ``seed``: a fresh one for every encoder."""
    return seeds.stream(seed, seeds.BENCHMARK_POLE_PROBES)


def pole_truth(
    splits: Splits, seed: int, *, kinds: Sequence[str] = PoleInformation.PROBES
) -> PoleTruth | None:
    """The pole metrics' inputs, or ``None`` when the dataset has no target pole (recorded
    scans) or comes from an env whose pole size is unknown. The pole-blind baseline's probes
    of ``kinds`` are scored here, once for every encoder (they depend on the dataset only;
    none where the dataset has no validation split)."""
    radius = POLE_RADIUS_BY_ENV.get(str(splits.test.collection.get("env_id")))
    named = dict(splits.named())
    if radius is None or not all(has_target(s.target_relative) for s in named.values()):
        return None
    lidar = splits.test.lidar_config()
    baselines = {
        name: pole_blind_features(
            split.ranges, pole_beams(split.ranges, split.target_relative, lidar, radius=radius),
            lidar,
        )
        for name, split in named.items()
    }  # fmt: skip
    order = seeds.stream(seed, seeds.BENCHMARK_POLE_CONTROLS).permutation(len(splits.test))
    scores = None
    if splits.validation is not None:
        targets = {name: split.target_relative for name, split in named.items()}
        scores = pole_baseline_scores(baselines, targets, kinds=kinds, rng=pole_probe_rng(seed))
    return PoleTruth(radius, baselines, splits.test.target_relative[order], scores)


def reconstruct_test(
    encoder: Encoder, label: str, splits: Splits, settings: RunSettings, pole: PoleTruth | None
) -> ReconstructionResult:
    """The reconstruction metrics of the test split (and its latents, as measured)."""
    return reconstruction_metrics(
        encoder,
        splits.test,
        image_config=settings.image_config,
        batch_size=settings.batch_size,
        seed=settings.seed,
        keep=settings.figure_scans,
        progress=settings.progress,
        label=label,
        pole_radius=None if pole is None else pole.radius,
        pole_controls=None if pole is None else pole.controls,
    )


def encoder_entries(encoder: Encoder, label: str) -> dict[str, Any]:
    """An encoder row's first entries: its name, input kind, latent size and beam count."""
    return {
        "name": label,
        "input_kind": encoder.input_kind,
        "latent_dim": int(encoder.latent_dim),
        "num_beams": getattr(encoder, "num_beams", None),
    }


def reconstruction_entries(result: ReconstructionResult) -> dict[str, Any]:
    """An encoder row's reconstruction entries: the true images' geometry, how it was
    decoded, each metric's summary over the test scans (``None`` without a decoder) and the
    pole reconstruction (``None`` without a pole)."""
    return {
        "image_size": result.image_config.size,
        "image_extent_m": result.image_config.extent,
        "reconstruction": result.method,
        **{
            metric: (summarize(result.errors[metric]) if result.errors is not None else None)
            for metric in RECONSTRUCTION_METRICS
        },
        "pole_reconstruction": None if result.pole is None else asdict(result.pole),
    }


def score_encoder(
    encoder: Encoder,
    label: str,
    splits: Splits,
    targets: Mapping[str, Mapping[str, FloatArray]],
    rl: RLLookup,
    settings: RunSettings,
    pole: PoleTruth | None = None,
    *,
    probe_set: ProbeSet | None = None,
) -> EncoderScore:
    """Reconstruction on test, the probes on every split's latents, the pole metrics (where
    the dataset has a pole), the RL result, the agent probes on ``probe_set`` (where given;
    else their entries hold ``None``), and ``bench_cpu_seconds``: all of it timed by
    ``time.process_time`` (CPU-seconds of every thread of the process)."""
    started = time.process_time()
    result = reconstruct_test(encoder, label, splits, settings, pole)
    latents = split_latents(encoder, label, splits, result.latents, settings)
    probes = probe_latents(latents, targets)
    pole_entries = {"pole_information": None}
    if pole is not None and splits.validation is not None:
        information = pole_information(
            latents,
            pole.baselines,
            {name: split.target_relative for name, split in splits.named()},
            baseline_scores=pole.baseline_scores,
            rng=pole_probe_rng(settings.seed),
        )
        pole_entries["pole_information"] = information.as_dict()
    entry = {
        **encoder_entries(encoder, label),
        "latent_activity": latent_activity(result.latents),
        **reconstruction_entries(result),
        **{target.key: probes[target.name].as_dict() for target in PROBE_TARGETS},
        **pole_entries,
        "rl": rl.entry(label),
    }
    if probe_set is None:
        entry.update(NO_AGENT_PROBES)
    else:
        entry.update(
            score_agent_probes(
                encoder, label, probe_set, seed=settings.seed, batch_size=settings.batch_size
            ).entry()
        )
    entry["bench_cpu_seconds"] = time.process_time() - started
    return EncoderScore(entry, result)


# -- step 5: Welch's tests ----------------------------------------------------------------------


def welch_rows(per_scan: Mapping[str, Mapping[str, FloatArray]]) -> list[dict[str, Any]]:
    """Welch's t-test per reconstruction metric between every pair of ``per_scan``'s encoders
    (in their order: metric, then first encoder, then second)."""
    labels = list(per_scan)
    rows = []
    for metric in RECONSTRUCTION_METRICS:
        for i, first in enumerate(labels):
            for second in labels[i + 1 :]:
                test = welch_t_test(per_scan[first][metric], per_scan[second][metric])
                rows.append(
                    {
                        "metric": metric,
                        "a": first,
                        "b": second,
                        "mean_a": test.mean_a,
                        "mean_b": test.mean_b,
                        "t": test.t,
                        "df": test.df,
                        "p": test.p,
                    }
                )
    return rows


# -- step 6: the results -------------------------------------------------------------------------


def dataset_entry(splits: Splits, max_scans: int | None, seed: int) -> dict[str, Any]:
    """The ``dataset`` entry of ``results.json``."""
    return {
        "folder": str(splits.folder),
        "env_id": splits.test.collection.get("env_id"),
        "num_beams": splits.test.lidar_config().num_beams,
        "scans": {
            "train": len(splits.train),
            "validation": 0 if splits.validation is None else len(splits.validation),
            "test": len(splits.test),
        },
        "max_scans": max_scans,
        "seed": seed,
    }


def per_scan_errors(scores: Sequence[EncoderScore]) -> dict[str, dict[str, FloatArray]]:
    """``{label: {"fp", "fn", "mse": (N,)}}`` of the encoders with reconstructions, in order."""
    return {
        score.entry["name"]: score.reconstruction.errors
        for score in scores
        if score.reconstruction.errors is not None
    }


def figure_inputs(
    splits: Splits, scores: Sequence[EncoderScore], settings: RunSettings
) -> FigureInputs:
    """What the figures show of the scored encoders (those with reconstructions)."""
    decoded = [score for score in scores if score.reconstruction.errors is not None]
    return FigureInputs(
        test=splits.test,
        kept={score.entry["name"]: score.reconstruction.kept for score in decoded},
        per_scan=per_scan_errors(scores),
        figure_scans=settings.figure_scans,
        labels=[score.entry["name"] for score in decoded],
        configs={score.entry["name"]: score.reconstruction.image_config for score in scores},
        default_config=settings.image_config,
    )


def _check_arguments(
    encoders: Sequence[Any],
    seed: int,
    batch_size: int,
    max_scans: int | None,
    agent_probes: bool,
    probe_episodes: int,
) -> None:
    check_integer("bench_encoders", "seed", seed, low=0, high=2**63 - 1)
    check_integer("bench_encoders", "batch_size", batch_size, low=1)
    if not isinstance(agent_probes, bool):
        raise TypeError(f"bench_encoders.agent_probes must be a bool, got {agent_probes!r}")
    check_integer("bench_encoders", "probe_episodes", probe_episodes, low=4, high=10**6)
    if max_scans is not None:
        check_integer("bench_encoders", "max_scans", max_scans, low=2)
    if len(encoders) == 0:
        raise ValueError("bench_encoders needs at least one encoder")


def bench_encoders(
    dataset_folder: str | os.PathLike,
    encoders: Sequence[Any],
    out_dir: str | os.PathLike,
    *,
    max_scans: int | None = None,
    rl_results: str | os.PathLike | Mapping[str, float] | None = None,
    seed: int = 0,
    batch_size: int = DEFAULT_BATCH_SIZE,
    image_config: OccupancyImageConfig = DEFAULT_IMAGE_CONFIG,
    progress: bool = True,
    command: str | None = None,
    agent_probes: bool = True,
    probe_episodes: int = DEFAULT_EPISODES,
) -> dict[str, Any]:
    """Benchmark encoders on a dataset's splits and write the results into ``out_dir``.

    Per encoder: the reconstruction metrics FP, FN, MSE on the test split (mean and sample std
    over its scans; see :mod:`~lidar_nav_envs.encoder_eval.reconstruction` for their exact
    definitions), the linear probes of :data:`~lidar_nav_envs.encoder_eval.probes.PROBE_TARGETS`
    (pole position, nearest-obstacle distance: fit on train, lambda chosen on validation,
    scored on test), the pole metrics, the agent probes (the expert's action, the reward and
    the collision read from the latent, :mod:`~lidar_nav_envs.encoder_eval.agent_probes`, on a
    probe set of ``probe_episodes`` oracle episodes in the dataset's env), where given the RL
    agent's late success, and the CPU-seconds the encoder's evaluation cost; between every pair
    of encoders Welch's t-test per reconstruction metric.

    Args:
        dataset_folder: a folder made by ``lidar-nav collect`` (or a preset name, see
            :func:`~lidar_nav_envs.encoder_eval.splits.resolve_dataset`); it needs train and
            test splits.
        encoders: bundled model names, ``"module:attribute"`` strings, protocol objects or
            torch modules. Strings label themselves; objects by their ``name`` attribute or
            class name.
        out_dir: created if needed; ``results.md``, ``results.csv``, ``results.json``,
            ``reconstructions.png`` and ``errors.png`` are written (atomically) into it.
        max_scans: at most this many scans per split (a seeded random subset), for quick runs.
        rl_results: an RL experiment folder
            (:func:`~lidar_nav_envs.encoder_eval.rl_results.read_rl_experiment`) or a mapping
            encoder label -> final success rate.
        seed: seeds the subsets, the reconstruction samples and the figure's scans (the streams
            ``BENCHMARK_*`` of :mod:`lidar_nav_envs.seeds`).
        batch_size: scans per encoder/decoder call.
        image_config: the true images' geometry for range encoders (image encoders use their
            own ``image_config``); the paper's 320 x 320 pixels over 20 m by default.
        progress: tqdm bars over the batches (on stderr); nothing is printed otherwise.
        command: the command line that ran the benchmark, recorded in the results.
        agent_probes: run the agent probes (a dataset of recorded scans skips them, saying so
            in ``agent_probes_note``); ``False``: their entries hold ``None``.
        probe_episodes: oracle episodes of the probe set (kept in ``out_dir`` as
            ``probe_set.npz`` and reused by a later run of the same configuration).

    Returns:
        The content of ``results.json`` (NaN as ``None``): ``dataset``, ``encoders`` (one entry
        per encoder: among others ``expert_action_r2_ridge``, ``expert_action_r2_mlp``,
        ``reward_auc_linear``, ``reward_auc_mlp``, ``collision_auc_linear``,
        ``collision_auc_mlp``, ``probe_cpu_seconds``, ``agent_probes``,
        ``bench_cpu_seconds``), ``welch``, ``rl``, ``agent_probes`` (the probe set, its split,
        seeds and reference rows; ``None`` when not run) and ``agent_probes_note`` (why not),
        ``metric_definitions``, ``per_scan``, ``files``.

    Raises:
        KeyError: an unknown bundled model name (the message lists the bundled models).
        EncoderError: an encoder cannot be imported or does not fit the dataset (input kind,
            beam count, image shape), naming it.
        DatasetError: the dataset is missing, damaged, or lacks a train or test split.
        BenchmarkError: ``rl_results`` is not an experiment folder, two encoders are to be
            compared without scipy installed, or ``out_dir`` holds a probe set of another
            configuration.
    """
    _check_arguments(encoders, seed, batch_size, max_scans, agent_probes, probe_episodes)
    splits = load_splits(resolve_dataset(dataset_folder), max_scans, seed)
    resolved = resolve_encoders(encoders, splits)
    rl = rl_lookup(rl_results)
    if len(resolved) > 1:
        require_scipy()
    settings = RunSettings(
        seed, batch_size, image_config, progress, figure_scans(splits.test, seed)
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    probe_set, probe_note = None, "agent probes turned off"
    reused = (out / PROBE_SET_FILE).exists()
    if agent_probes:
        probe_set, probe_note = agent_probe_set(
            splits, out, episodes=probe_episodes, seed=seed, progress=progress
        )
    targets = probe_targets(dict(splits.named()))
    pole = pole_truth(splits, seed)
    scores = [
        score_encoder(encoder, label, splits, targets, rl, settings, pole, probe_set=probe_set)
        for label, encoder in resolved
    ]
    figures = write_figures(out, figure_inputs(splits, scores, settings))
    results = {
        "dataset": dataset_entry(splits, max_scans, seed),
        "encoders": [score.entry for score in scores],
        "welch": welch_rows(per_scan_errors(scores)),
        "rl": {"source": rl.source, "references": rl.references},
        "agent_probes": (
            None
            if probe_set is None
            else {
                **probe_set_entry(probe_set, seed=seed),
                "file": str(out / PROBE_SET_FILE),
                "reused": reused,
            }
        ),
        "agent_probes_note": probe_note,
        "metric_definitions": METRIC_DEFINITIONS,
        "per_scan": {
            label: {metric: values.tolist() for metric, values in errors.items()}
            for label, errors in per_scan_errors(scores).items()
        },
        "figure_scans": list(settings.figure_scans),
        "command": command,
        "machine": machine_record(precision=shared_precision(resolved)),
        "files": {
            "markdown": str(out / "results.md"),
            "csv": str(out / "results.csv"),
            "json": str(out / "results.json"),
            **figures,
        },
    }
    results["board"] = agent_verdicts(results["encoders"], results["dataset"]["env_id"])
    results = jsonable(results)
    write_report(out, results)
    return results


def agent_verdicts(rows: list[dict[str, Any]], env_id: str | None) -> dict[str, Any]:
    """The encoder board's verdict on each row (``predicted_late_success``,
    ``predicted_interval``, ``verdict``, set in place; ``None`` where the board does not
    apply), and ``results.json``'s ``board``: what the verdicts stand on, or why there are
    none (:mod:`lidar_nav_envs.board`)."""
    try:
        board = read_board()
    except BoardError as error:
        board, note = None, f"no encoder board: {error}"
    else:
        note = None if env_id == board.env_id else (
            f"the encoder board is of {board.env_id}; no verdict for a {env_id} dataset"
        )  # fmt: skip
    if board is None or board.predictor is None or note is not None:
        for row in rows:
            row.update(predicted_late_success=None, predicted_interval=None, verdict=None)
        return {"note": note or "the encoder board has no predictor yet"}
    for row in rows:
        row.update(verdict_entry(row_verdict(row, board)))
    return {**board_summary(board), "note": None}


def shared_precision(resolved: Sequence[tuple[str, Encoder]]) -> str | None:
    """The encoders' precision where they share one (torch encoders: theirs; others fp32)."""
    found = {str(getattr(encoder, "precision", "fp32")) for _, encoder in resolved}
    return found.pop() if len(found) == 1 else None


__all__ = [
    "EncoderScore",
    "PoleTruth",
    "RunSettings",
    "agent_probe_set",
    "agent_verdicts",
    "bench_encoders",
    "dataset_entry",
    "encoder_entries",
    "figure_inputs",
    "figure_scans",
    "per_scan_errors",
    "pole_probe_rng",
    "pole_truth",
    "reconstruct_test",
    "reconstruction_entries",
    "resolve_encoders",
    "score_encoder",
    "shared_precision",
    "split_latents",
    "welch_rows",
]
