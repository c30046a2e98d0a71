"""The benchmark's report: ``results.md``, ``results.csv`` and ``results.json``.

Everything here works on the results mapping that :func:`~lidar_nav_envs.encoder_eval.run.
bench_encoders` returns (the content of ``results.json``), so a report can be written again
from a saved ``results.json``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs.encoder_eval.agent_probes import CV_FOLDS, HEADLINE_KEYS, HELD_OUT_FRACTION
from lidar_nav_envs.encoder_eval.latents import ACTIVITY_THRESHOLD
from lidar_nav_envs.encoder_eval.probes import FALLBACK_LAMBDA, PROBE_TARGETS, RIDGE_LAMBDAS
from lidar_nav_envs.encoder_eval.reconstruction import RECONSTRUCTION_METRICS
from lidar_nav_envs.io import write_json, write_text
from lidar_nav_envs.success import LATE_EPOCHS

METRIC_DEFINITIONS = {
    "latent": "z = the posterior MEAN of the encoder (not a posterior sample)",
    "truth": "occupancy_images(true ranges): bool H x W local image, True = occupied",
    "sample": (
        "image VAE: Bernoulli sample of every pixel with p = sigmoid(logits); range VAE: one "
        "Gaussian sample of every beam's range drawn into an image with occupancy_images; other "
        "encoders: reconstruct(inputs, rng)[0]"
    ),
    "expectation": (
        "image VAE: per-pixel probabilities sigmoid(logits); range VAE: the mean ranges drawn "
        "into a (binary) image; other encoders: reconstruct(inputs, rng)[1]"
    ),
    "fp": "pixels occupied in the sample but free in the true image (count per scan)",
    "fn": "pixels free in the sample but occupied in the true image (count per scan)",
    "mse": (
        "sum over all H x W pixels of (expectation - truth)^2 per scan: a per-image SUM "
        "(the paper's 160-620 values), not a per-pixel mean"
    ),
    "std": "sample standard deviation over the test scans (ddof=1)",
    "latent_activity": (
        f"active dims: latent dimensions whose posterior mean has a variance above "
        f"{ACTIVITY_THRESHOLD} across the test scans (Burda et al. 2016; the others collapsed "
        "onto the prior and say the same for every scan)"
    ),
    "welch": (
        "Welch's unequal-variance t-test between two encoders' per-scan values: t, "
        "Welch-Satterthwaite df, two-sided p"
    ),
    "probe": (
        "ridge regression from standardised posterior means, fit on train, lambda from "
        f"{list(RIDGE_LAMBDAS)} by validation MSE (fixed {FALLBACK_LAMBDA} without a validation "
        "split), scored on test"
    ),
    **{target.key: target.definition for target in PROBE_TARGETS},
    "rl_success": (
        f"late success (the mean success_rate of a seed's last {LATE_EPOCHS} evaluations, the "
        "experiment's figure), mean over the seeds of the experiment setup whose agent used "
        "this encoder"
    ),
    "agent_probes": (
        "on the probe set (the scripted oracle's states in the dataset's env), the encoder's "
        f"posterior means; fitted on {1 - HELD_OUT_FRACTION:.0%} of the episodes (penalties by "
        f"{CV_FOLDS}-fold cross-validation over episodes, the MLPs (2 x 64) early-stopped on one "
        f"fold), scored on the other {HELD_OUT_FRACTION:.0%}"
    ),
    "expert_action": (
        "R^2 (variance-weighted over x and y) of the oracle's action, the relative target it "
        "proposes (robot frame, m), predicted from the latent by ridge / a small MLP"
    ),
    "reward": (
        "AUC of whether the straight path to a candidate target reaches the pole (the env's "
        "reward), from the latent and the candidate: logistic regression on [z, a, z a_x, "
        "z a_y, z^2, a^2, a_x a_y] (linear) / a small MLP on [z, a]; 0.5 is chance"
    ),
    "collision": (
        "AUC of whether the straight path to a candidate target hits a wall or another "
        "obstacle first (the env's collision), with the reward probe's candidates and models"
    ),
    "goal_observed_expert": (
        "R^2 of the oracle's action from the latent and the goal (the pole's centre, robot "
        "frame, m: what an agent with the goal observed is given) minus from the goal alone, "
        "by a small MLP: what the latent adds to the goal about the expert's move"
    ),
    "bench_cpu_seconds": (
        "CPU-seconds (time.process_time, every thread) of the encoder's whole evaluation: "
        "reconstruction, probes, pole metrics and agent probes (probe_cpu_seconds: encoding "
        "the probe set and the agent probes)"
    ),
}
"""The definitions written into ``results.json`` and ``results.md``."""

HEADLINE_HEADINGS: dict[str, str] = {
    "expert_action_r2_ridge": "expert R² ridge",
    "expert_action_r2_mlp": "expert R² MLP",
    "reward_auc_linear": "reward AUC linear",
    "reward_auc_mlp": "reward AUC MLP",
    "collision_auc_linear": "collision AUC linear",
    "collision_auc_mlp": "collision AUC MLP",
    "expert_action_gain_goal_observed": "expert gain, goal observed",
}
"""The tables' heading of each of the agent probes' :data:`HEADLINE_KEYS`."""

CSV_COLUMNS = (
    "encoder",
    "input_kind",
    "latent_dim",
    "active_dims",
    "image_size",
    "test_scans",
    "reconstruction",
    *(f"{metric}_{part}" for metric in RECONSTRUCTION_METRICS for part in ("mean", "std")),
    *(f"{target.key}_{part}" for target in PROBE_TARGETS for part in ("r2", "rmse_m", "lambda")),
    "rl_setup",
    "rl_seeds",
    "rl_success",
    *HEADLINE_KEYS,
    "probe_cpu_seconds",
    "bench_cpu_seconds",
)
"""Columns of ``results.csv`` (one row per encoder; empty cells where not available)."""

_COST_COLUMNS = (*HEADLINE_KEYS, "probe_cpu_seconds", "bench_cpu_seconds")
"""The columns of results written before the benchmark ran the agent probes and timed itself."""

_OLD_CSV_COLUMNS = tuple(c for c in CSV_COLUMNS if c not in ("active_dims", *_COST_COLUMNS))
"""The columns of results written before the benchmark counted active latent dimensions."""


def has_costs(results: Mapping[str, Any]) -> bool:
    """Whether ``results`` hold the agent probes' entries and the encoders' CPU-seconds
    (results written before are rendered as they were written)."""
    return any("bench_cpu_seconds" in entry for entry in results["encoders"])


def held_headline_keys(results: Mapping[str, Any]) -> tuple[str, ...]:
    """The agent probes' :data:`HEADLINE_KEYS` that ``results`` hold (results written before
    the collision probe lack its two, and are rendered as they were written)."""
    return tuple(k for k in HEADLINE_KEYS if any(k in entry for entry in results["encoders"]))


def _headline_cells(keys: tuple[str, ...]) -> str:
    return "".join(f" {HEADLINE_HEADINGS[key]} |" for key in keys)


def counts_active_dims(results: Mapping[str, Any]) -> bool:
    """Whether ``results`` hold the active-dimension counts (results written before the
    benchmark counted them are rendered as they were written)."""
    return any("latent_activity" in entry for entry in results["encoders"])


def jsonable(value: Any) -> Any:
    """``value`` with numpy arrays and scalars as Python ones, paths as strings, NaN as None."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return None if math.isnan(number) else number
    if isinstance(value, Path):
        return str(value)
    return value


def write_report(out: Path, results: Mapping[str, Any]) -> None:
    """``results.md``, ``results.csv`` and ``results.json`` in ``out``, each written atomically."""
    write_text(out / "results.md", results_markdown(results))
    write_text(out / "results.csv", results_csv(results))
    write_json(out / "results.json", results)


# -- results.md ---------------------------------------------------------------------------------


def _number(value: Any, spec: str = ".3f") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return format(value, spec)


def _mean_std(summary: Mapping[str, Any] | None) -> str:
    if summary is None:
        return "–"
    return f"{_number(summary['mean'], '.1f')} ± {_number(summary['std'], '.1f')}"


def _input(entry: Mapping[str, Any], num_beams: int) -> str:
    if entry["input_kind"] == "image":
        return f"image {entry['image_size']}²"
    return f"ranges ({entry.get('num_beams') or num_beams})"


def _heading_lines(results: Mapping[str, Any]) -> list[str]:
    dataset = results["dataset"]
    scans = dataset["scans"]
    return [
        f"# Encoder benchmark on {dataset['folder']}",
        "",
        f"{dataset.get('env_id')}, {dataset['num_beams']} beams; scans: train {scans['train']}, "
        f"validation {scans['validation']}, test {scans['test']}"
        + (f" (at most {dataset['max_scans']} per split)" if dataset.get("max_scans") else "")
        + f"; seed {dataset['seed']}.",
        *([f"Command: `{results['command']}`."] if results.get("command") else []),
        "",
    ]


def _table_lines(results: Mapping[str, Any]) -> list[str]:
    num_beams = results["dataset"]["num_beams"]
    counted = counts_active_dims(results)
    probe_headings = "".join(
        f"probe {t.heading} R² | probe {t.heading} RMSE (m) | " for t in PROBE_TARGETS
    )
    costs = has_costs(results)
    held = held_headline_keys(results)
    lines = [
        "| encoder | input | k | "
        + ("active dims | " if counted else "")
        + "FP (mean ± std) | FN | MSE (sum over pixels) | "
        + probe_headings
        + "RL late success |"
        + (f"{_headline_cells(held)} CPU-s |" if costs else ""),
        "|---|---|---:|"
        + ("---:|" if counted else "")
        + "---:|---:|---:|"
        + "---:|---:|" * len(PROBE_TARGETS)
        + "---:|"
        + ("---:|" * (len(held) + 1) if costs else ""),
    ]
    for entry in results["encoders"]:
        rl = entry.get("rl") or {}
        probes = "".join(
            f"{_number(entry[t.key]['r2'])} | {_number(entry[t.key]['rmse_m'])} | "
            for t in PROBE_TARGETS
        )
        lines.append(
            f"| {entry['name']} | {_input(entry, num_beams)} | {entry['latent_dim']} | "
            + (f"{_number(active_dims(entry), 'd')} | " if counted else "")
            + f"{_mean_std(entry['fp'])} | {_mean_std(entry['fn'])} | {_mean_std(entry['mse'])} | "
            + probes
            + f"{_number(rl.get('success'), '.2f')} |"
            + (
                "".join(f" {_number(entry.get(key))} |" for key in held)
                + f" {_number(entry.get('bench_cpu_seconds'), '.0f')} |"
                if costs
                else ""
            )
        )
    return lines


def active_dims(entry: Mapping[str, Any]) -> int | None:
    """An encoder entry's count of active latent dimensions (``None`` in results written before
    the benchmark counted them, or with fewer than two test scans)."""
    return (entry.get("latent_activity") or {}).get("active")


def _note_lines(results: Mapping[str, Any], definitions: Mapping[str, str]) -> list[str]:
    probe_notes = " ".join(f"{t.caption}: {definitions[t.key]}." for t in PROBE_TARGETS)
    lines = [
        "",
        *(
            (f"Active dims: {definitions['latent_activity']}.", "")
            if counts_active_dims(results)
            else ()
        ),
        f"FP, FN, MSE on the test split, decoded from {definitions['latent']}. "
        f"FP: {definitions['fp']}; FN: {definitions['fn']}; both from a sample of the "
        f"generative model ({definitions['sample']}). MSE: {definitions['mse']}, of the "
        f"expectation ({definitions['expectation']}). ± is the {definitions['std']}. "
        "– : not available (an encoder without a decoder or `reconstruct`, or no RL result).",
        "",
        f"Probes: {definitions['probe']}. {probe_notes}",
    ]
    sizes = {(e["image_size"], e["image_extent_m"]) for e in results["encoders"] if e["fp"]}
    if len(sizes) > 1:
        lines += [
            "",
            "Note: the encoders' reconstructions use different image geometries "
            f"{sorted(sizes)}; pixel counts are comparable only within one geometry.",
        ]
    return lines


def _rl_lines(results: Mapping[str, Any], definitions: Mapping[str, str]) -> list[str]:
    rl = results.get("rl") or {}
    if not rl.get("source"):
        return []
    references = rl.get("references") or {}
    named = ", ".join(
        f"{name} {_number(ref.get('success_rate'), '.2f')}"
        for name, ref in references.items()
        if isinstance(ref, Mapping)
    )
    rows = ", ".join(
        f"{entry['name']} from the setup {entry['rl']['setup']}"
        for entry in results["encoders"]
        if (entry.get("rl") or {}).get("setup")
    )
    return [
        "",
        f"RL: {definitions['rl_success']} ({rl['source']}"
        + (f": {rows}" if rows else "")
        + ")"
        + (
            f"; reference agents on the same episodes: {named}"
            if references
            else "; no reference agents recorded"
        )
        + ".",
    ]


def _agent_probe_lines(results: Mapping[str, Any], definitions: Mapping[str, str]) -> list[str]:
    """The agent probes' section: what they are, the probe set, the reference rows, or why
    they did not run (empty for results written before the benchmark ran them)."""
    if not has_costs(results):
        return []
    lines = ["", "## The agent probes", ""]
    entry = results.get("agent_probes")
    if not entry:
        return [*lines, f"{results.get('agent_probes_note') or 'agent probes not run'}."]
    probe_set = entry["probe_set"]
    config = probe_set["config"]
    held = held_headline_keys(results)
    lines += [
        f"Agent probes: {definitions['agent_probes']}. Expert action: "
        f"{definitions['expert_action']}. Reward: {definitions['reward']}. "
        + (f"Collision: {definitions['collision']}. " if "collision_auc_mlp" in held else "")
        + (
            f"Expert gain, goal observed: {definitions['goal_observed_expert']}. "
            if "expert_action_gain_goal_observed" in held
            else ""
        )
        + f"CPU-s: {definitions['bench_cpu_seconds']}.",
        "",
        f"Probe set: {config['episodes']:,} {config['env_id']} episodes of the {config['agent']} "
        f"(seed {config['seed']}): {probe_set['states']:,} states, {probe_set['candidates']:,} "
        f"candidates ({_number(probe_set['reaching_fraction'], '.2f')} reach the pole"
        + (
            f", {_number(probe_set['colliding_fraction'], '.2f')} hit an obstacle first); "
            if "colliding_fraction" in probe_set
            else "); "
        )
        + f"{entry['fit_episodes']} episodes fit, {entry['held_out_episodes']} held out; built in "
        f"{_number(probe_set['cpu_seconds'], '.1f')} CPU-s"
        + (" (reused from its file)" if entry.get("reused") else "")
        + ".",
        "",
        f"| reference |{_headline_cells(held)}",
        "|---|" + "---:|" * len(held),
    ]
    for name, row in sorted(entry["references"].items()):  # results.json sorts its keys
        cells = " | ".join(_number(row.get(key)) for key in held)
        lines.append(f"| {name} | {cells} |")
    lines += [
        "",
        "References, probed alike: pole-position, the pole's true centre in the robot frame "
        "(what a latent that holds the pole exactly gives: the top to reach); pole-blind, the "
        "scan's room without the pole (bounding box and centroid: what a latent that misses "
        "the pole still gives, e.g. from where poles stand in rooms).",
    ]
    return lines


def _welch_lines(results: Mapping[str, Any]) -> list[str]:
    lines = ["", "## Welch's t-test (unequal variances, two-sided)", ""]
    if not results["welch"]:
        return [*lines, "No pair of encoders with reconstructions to compare."]
    lines += [
        "| metric | encoder A | encoder B | mean A − mean B | t | df | p |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for row in results["welch"]:
        difference = (
            None
            if row["mean_a"] is None or row["mean_b"] is None
            else row["mean_a"] - row["mean_b"]
        )
        lines.append(
            f"| {row['metric'].upper()} | {row['a']} | {row['b']} | "
            f"{_number(difference, '.2f')} | {_number(row['t'], '.3f')} | "
            f"{_number(row['df'], '.1f')} | {_number(row['p'], '.3g')} |"
        )
    return lines


def _pole_lines(results: Mapping[str, Any]) -> list[str]:
    """The pole section: does each encoder carry the target pole? (Empty without a pole.)"""
    entries = [
        e for e in results["encoders"] if e.get("pole_reconstruction") or e.get("pole_information")
    ]
    if not entries:
        return []
    lines = [
        "",
        "## The target pole",
        "",
        "| encoder | p(occupied) pole / wall pixels | sample near pole (chance) | range error "
        "pole / other beams (m) | MLP R^2 baseline / latent / both | gain MLP | gain ridge "
        "| gain k-NN |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for entry in entries:
        rec = entry.get("pole_reconstruction") or {}
        info = entry.get("pole_information") or {}
        mlp = info.get("mlp") or {}

        def r2(name: str, probe: Mapping[str, Any] = mlp) -> str:
            return _number((probe.get(name) or {}).get("r2"), ".2f")

        lines.append(
            f"| {entry['name']} | {_number(rec.get('pole_probability'), '.4f')} / "
            f"{_number(rec.get('wall_probability'), '.3f')} | "
            f"{_number(rec.get('near_pole_fraction'), '.2f')} "
            f"({_number(rec.get('near_pole_chance'), '.2f')}) | "
            f"{_number(rec.get('pole_range_error'), '.2f')} / "
            f"{_number(rec.get('other_range_error'), '.2f')} | "
            f"{r2('baseline')} / {r2('latent')} / {r2('combined')} | "
            f"{_number(mlp.get('gain'), '+.2f')} | "
            f"{_number((info.get('ridge') or {}).get('gain'), '+.2f')} | "
            f"{_number((info.get('knn') or {}).get('gain'), '+.2f')} |"
        )
    scans = next((e["pole_reconstruction"].get("scans") for e in entries
                  if e.get("pole_reconstruction")), None)  # fmt: skip
    lines += [
        "",
        "Pole pixels: those drawn by beams ending within the pole's radius + 0.05 m of its "
        "centre; wall pixels: every other occupied pixel; p: the decoder's expected occupancy "
        "there (mean over "
        + (f"{scans} test scans" if scans else "the test scans")
        + " whose pole stands clear of the rest, no other pixel within 0.3 m; – for an encoder "
        "without a decoder). Sample near pole: scans whose generative sample has an "
        "occupied pixel within 0.3 m of the pole centre (chance: at another scan's pole "
        "position). R^2 of the pole position (robot frame) on test from a pole-blind baseline "
        "(the pole-free scan's bounding box and centroid), the latent, and both; gain = "
        "R^2(both) − R^2(baseline), what the latent adds about the pole. MLP: the agent's size "
        "(2 x 128), early-stopped on validation; ridge and k-NN: chosen on validation.",
    ]
    return lines


def results_markdown(results: Mapping[str, Any]) -> str:
    """The Markdown report of the benchmark's results: the table, then Welch's tests."""
    definitions = results.get("metric_definitions", METRIC_DEFINITIONS)
    lines = [
        *_heading_lines(results),
        *_table_lines(results),
        *_note_lines(results, definitions),
        *_rl_lines(results, definitions),
        *_pole_lines(results),
        *_agent_probe_lines(results, definitions),
        *_verdict_lines(results),
        *_welch_lines(results),
    ]
    return "\n".join(lines) + "\n"


def _verdict_lines(results: Mapping[str, Any]) -> list[str]:
    """The encoder board's verdict on each encoder (``results["board"]``; older results have
    none)."""
    board = results.get("board")
    if not board:
        return []
    if board.get("note"):
        return ["", f"Agent verdict: none ({board['note']})."]
    lines = [
        "",
        f"Agent verdict: late success predicted from {board['metric']} by the encoder board "
        f"({board['members']} {board['env_id']} encoders, latent-only TD3, "
        f"{board['budget_steps']:,} steps x {len(board['seeds'])} seeds; learned pole-blind "
        f"control {board['control_late_success']:.2f}; leave-one-encoder-out error "
        f"{board['loo_mean_absolute_error']:.2f}; {board['coverage']:.0%} interval, trusted "
        f"where narrower than {board['max_trusted_width']:g} and inside the board's range).",
        "",
        "| encoder | predicted late success | interval | place on the board | trusted |",
        "|---|---:|---|---|---|",
    ]
    for entry in results["encoders"]:
        found = entry.get("verdict") or {}
        interval = entry.get("predicted_interval")
        lines.append(
            f"| {entry['name']} | {_number(entry.get('predicted_late_success'), '.2f')} | "
            + (f"[{interval[0]:.2f}, {interval[1]:.2f}]" if interval else "–")
            + f" | {found.get('place', '–')} | "
            + ("yes" if found.get("trusted") else f"no: {found.get('reason') or 'no prediction'}")
            + " |"
        )
    return lines


# -- results.csv --------------------------------------------------------------------------------


def _csv_row(entry: Mapping[str, Any], test_scans: int) -> dict[str, Any]:
    rl = entry.get("rl") or {}
    row: dict[str, Any] = {
        "encoder": entry["name"],
        "input_kind": entry["input_kind"],
        "latent_dim": entry["latent_dim"],
        "active_dims": active_dims(entry),
        "image_size": entry["image_size"],
        "test_scans": test_scans,
        "reconstruction": entry["reconstruction"],
        "rl_setup": rl.get("setup"),
        "rl_seeds": rl.get("seeds"),
        "rl_success": rl.get("success"),
        **{key: entry.get(key) for key in _COST_COLUMNS},
    }
    for target in PROBE_TARGETS:
        for part in ("r2", "rmse_m", "lambda"):
            row[f"{target.key}_{part}"] = entry[target.key][part]
    for metric in RECONSTRUCTION_METRICS:
        summary = entry[metric] or {}
        row[f"{metric}_mean"] = summary.get("mean")
        row[f"{metric}_std"] = summary.get("std")
    return row


def results_csv(results: Mapping[str, Any]) -> str:
    """The ``results.csv`` text: :data:`CSV_COLUMNS`, one row per encoder (without
    ``active_dims`` for results written before the benchmark counted them)."""
    if has_costs(results):
        held = held_headline_keys(results)
        columns = tuple(c for c in CSV_COLUMNS if c not in HEADLINE_KEYS or c in held)
    elif counts_active_dims(results):
        columns = tuple(c for c in CSV_COLUMNS if c not in _COST_COLUMNS)
    else:
        columns = _OLD_CSV_COLUMNS
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    test_scans = results["dataset"]["scans"]["test"]
    for entry in results["encoders"]:
        row = _csv_row(entry, test_scans)
        writer.writerow({key: "" if value is None else value for key, value in row.items()})
    return buffer.getvalue()


__all__ = [
    "CSV_COLUMNS",
    "METRIC_DEFINITIONS",
    "has_costs",
    "jsonable",
    "results_csv",
    "results_markdown",
    "write_report",
]
