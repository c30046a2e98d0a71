"""Building the board from its files: each member's experiment folder and the benchmark.

:func:`build_board` reads, for every member, the experiment folder its agents trained in
(``summary.json``'s late success per seed, each seed's ``evaluations.csv``) and its row of one
``bench-encoders`` ``results.json``, then correlates every metric with the late success over
the members and calibrates the predictor on the best one (:mod:`.statistics`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs.board.metrics import BOARD_METRICS, metrics_of
from lidar_nav_envs.board.records import BOARD_FORMAT, BoardError, calibration_entry
from lidar_nav_envs.board.statistics import (
    best_metric,
    calibrate,
    rank_correlation,
    seed_reliability,
    selection_loo_error,
)
from lidar_nav_envs.io import read_csv_rows
from lidar_nav_envs.success import LATE_EPOCHS, late_success, success_area

WANTED_CEILING = 0.9
"""The seed-reliability ceiling for which ``board.json`` says how many seeds it takes
(``seed_reliability.seeds_for_ceiling``): a board whose seeds rank its members this surely can
show a metric at the goal's rho of 0.8."""


def _seed_curves(setup_folder: Path) -> list[list[dict[str, str]]]:
    return [
        read_csv_rows(path)
        for path in sorted(setup_folder.glob("seed-*/evaluations.csv"))
        if path.is_file()
    ]


def agent_result(experiment: str | os.PathLike, setup: str) -> dict[str, Any]:
    """One setup's agents in an experiment folder: late success per seed and their mean, each
    seed's success curve (one rate per evaluation), the area under the success curve, the
    epochs, the steps, and the wall seconds of its run.

    Raises:
        BoardError: the folder holds no evaluations of ``setup``.
    """
    folder = Path(experiment)
    curves = _seed_curves(folder / setup)
    if not curves or not all(curves):
        raise BoardError(f"{folder / setup} holds no evaluations.csv of every seed")
    success = [[float(row["success_rate"]) for row in rows] for rows in curves]
    seconds = [float(rows[-1]["wall_seconds"]) for rows in curves if "wall_seconds" in rows[-1]]
    per_seed = [late_success(s) for s in success]
    return {
        "late_success": float(np.mean(per_seed)),
        "late_success_per_seed": per_seed,
        "success_per_seed": success,
        "auc": float(np.mean([success_area(s) for s in success])),
        "epochs": [len(s) for s in success],
        "steps": [int(rows[-1]["steps"]) for rows in curves],
        # the seeds train stacked in one process (the batched engine): its wall time
        "agent_seconds": max(seconds) if seconds else None,
    }


def bench_rows(
    results: str | os.PathLike | Sequence[str | os.PathLike],
) -> dict[str, dict[str, Any]]:
    """The encoder rows of one or more ``bench-encoders`` ``results.json``, by their name (the
    spec; a later file's row replaces an earlier one's)."""
    paths = [results] if isinstance(results, str | os.PathLike) else list(results)
    rows: dict[str, dict[str, Any]] = {}
    for path in map(Path, paths):
        try:
            record = json.loads(path.read_text())
            rows.update({row["name"]: row for row in record["encoders"]})
        except (OSError, json.JSONDecodeError, KeyError, TypeError) as error:
            raise BoardError(f"{path} is not a bench-encoders results.json: {error}") from error
    return rows


def _finite(value: float | None) -> float:
    return math.nan if value is None else float(value)


def _or_none(value: float) -> float | None:
    """A figure for ``board.json``: ``None`` where it is not a number (JSON has no NaN)."""
    return value if math.isfinite(value) else None


def _seed_reliability_entry(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """``board.json``'s ``seed_reliability``
    (:func:`~lidar_nav_envs.board.statistics.seed_reliability` of the members' late success
    per seed), or ``None`` where the members do not share 2 or more seeds or are fewer than 4."""
    seeds = {len(row["late_success_per_seed"]) for row in rows}
    if len(rows) < 4 or len(seeds) != 1 or seeds.pop() < 2:
        return None
    found = seed_reliability([row["late_success_per_seed"] for row in rows])
    return {
        "between_seeds": _or_none(found.between_seeds),
        "of_mean": _or_none(found.of_mean),
        "ceiling": _or_none(found.ceiling),
        "seeds": found.seeds,
        "members": found.members,
        "seeds_for_ceiling": {
            "ceiling": WANTED_CEILING,
            "seeds": found.seeds_for(WANTED_CEILING),
        },
    }


def build_board(
    *,
    members: Mapping[str, str],
    agents: str | os.PathLike,
    bench_results: str | os.PathLike | Sequence[str | os.PathLike],
    control: str,
    budget_steps: int,
    seeds: Sequence[int],
    env_id: str = "SimpleRoom-v0",
    commands: Sequence[str] = (),
    seed: int = 0,
    bench_max_scans: int | None = None,
    verdict_results: str | os.PathLike | None = None,
    recorded_agents: Mapping[str, Mapping[str, Any]] | None = None,
    control_what: str = "learned pole-blind control",
) -> dict[str, Any]:
    """The board's record (``board.json``) of ``members`` (name -> encoder spec) whose agents
    trained in ``agents/NAME`` (an experiment folder with the setup ``NAME``) and whose
    benchmark rows are in ``bench_results`` (one ``results.json`` or several); the folder
    ``agents/CONTROL`` holds the learned pole-blind control. Members without finished agent
    runs or benchmark rows are left out and listed under ``missing``.

    ``bench_max_scans``: the benchmark's scans per split (recorded: ``bench-encoders
    --verdict-only`` uses it). ``verdict_results``: a ``verdict.json`` of ``bench-encoders
    --verdict-only`` on the members, whose CPU-seconds per encoder are the predictor's cost
    (used where its metric is the predictor's). ``recorded_agents``: name -> an
    :func:`agent_result` read earlier (the board script keeps them in ``agents.json``: the
    agents take hours, their experiment folders are not kept), used for a member or the
    control whose experiment folder holds none. ``control_what``: what the control is, in
    words (the report's).
    """
    agents = Path(agents)
    recorded = dict(recorded_agents or {})

    def result_of(name: str) -> dict[str, Any]:
        try:
            return agent_result(agents / name, name)
        except BoardError:
            if name in recorded:
                return dict(recorded[name])
            raise

    rows_by_spec = bench_rows(bench_results)
    verdict = _verdict_costs(verdict_results)
    rows, missing = [], {}
    for name, spec in members.items():
        try:
            result = result_of(name)
        except BoardError as error:
            missing[name] = str(error)
            continue
        if min(result["steps"]) < budget_steps:
            missing[name] = f"its agents reached {min(result['steps'])} of {budget_steps} steps"
            continue
        bench = rows_by_spec.get(spec)
        if bench is None:
            missing[name] = f"no benchmark row {spec!r}"
            continue
        rows.append(
            {
                "encoder": name,
                "spec": spec,
                "late_success": result["late_success"],
                "late_success_per_seed": result["late_success_per_seed"],
                "seeds": len(result["late_success_per_seed"]),
                "auc": result["auc"],
                "agent_seconds": result["agent_seconds"],
                "bench_cpu_seconds": bench.get("bench_cpu_seconds"),
                "probe_cpu_seconds": bench.get("probe_cpu_seconds"),
                "verdict_cpu_seconds": verdict["seconds"].get(spec),
                "input_kind": bench.get("input_kind"),
                "latent_dim": bench.get("latent_dim"),
                "metrics": metrics_of(bench),
            }
        )
    late = np.array([row["late_success"] for row in rows], dtype=np.float64)
    correlations, found_all = [], []
    for metric in BOARD_METRICS:
        values = np.array([_finite(row["metrics"][metric.name]) for row in rows], np.float64)
        found = rank_correlation(metric.name, values, late, seed=seed)
        found_all.append(found)
        correlations.append(
            {
                "metric": metric.name,
                "spearman": _or_none(found.spearman),
                "ci": [_or_none(bound) for bound in found.ci],
                "kendall": _or_none(found.kendall),
                "n": found.n,
                "cost": metric.cost,
                "definition": metric.definition,
            }
        )
    predictor = None
    if any(math.isfinite(c.spearman) for c in found_all):
        best = best_metric(found_all)
        values = np.array([_finite(row["metrics"][best.metric]) for row in rows], np.float64)
        predictor = calibration_entry(calibrate(best.metric, values, late))
        columns = {
            metric.name: [_finite(row["metrics"][metric.name]) for row in rows]
            for metric in BOARD_METRICS
        }
        error, chosen = selection_loo_error(columns, late, seed=seed)
        # the predictor's own error refits its line without each encoder; this one also
        # chooses the metric again without it (the recipe's error, selection included)
        predictor["selection_loo_mean_absolute_error"] = error
        predictor["selection_loo_metrics"] = chosen
    return {
        "cost": _cost(rows, predictor, verdict),
        "format": BOARD_FORMAT,
        "bench_max_scans": bench_max_scans,
        "env_id": env_id,
        "budget_steps": int(budget_steps),
        "seeds": [int(s) for s in seeds],
        "agent": {
            "what": "the paper's latent-only TD3 (lidar-nav experiment, batched engine)",
            "late_success": f"mean success rate of a seed's last {LATE_EPOCHS} evaluations, "
            "mean over the seeds",
            "auc": "mean success rate over all of a seed's evaluations (the area under the "
            "success curve over the budget, scaled to [0, 1]), mean over the seeds",
        },
        "control": {"name": control, "what": control_what, **result_of(control)},
        "encoders": rows,
        "correlations": correlations,
        "seed_reliability": _seed_reliability_entry(rows),
        "predictor": predictor,
        "missing": missing,
        "commands": list(commands),
    }


def _verdict_costs(path: str | os.PathLike | None) -> dict[str, Any]:
    """``{"metric", "seconds": {spec: CPU-s}, "dataset_cpu_seconds"}`` of a ``verdict.json``
    (empty where none is given)."""
    if path is None:
        return {"metric": None, "seconds": {}, "dataset_cpu_seconds": None}
    try:
        record = json.loads(Path(path).read_text())
        return {
            "metric": record["metric"],
            "seconds": {row["name"]: row["verdict_cpu_seconds"] for row in record["encoders"]},
            "dataset_cpu_seconds": record["dataset_cpu_seconds"],
        }
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as error:
        raise BoardError(
            f"{path} is not a bench-encoders --verdict-only verdict.json: {error}"
        ) from error


def _cost(
    rows: list[dict[str, Any]], predictor: dict[str, Any] | None, verdict: dict[str, Any]
) -> dict[str, Any]:
    """What the metrics cost beside the agent runs they stand for (medians over the members
    with both figures): the whole benchmark of one encoder, and the predictor's metric alone
    (``bench-encoders --verdict-only``, where its ``verdict.json`` is of the predictor's
    metric; else the part of the benchmark that computes it)."""
    by_cost = {metric.name: metric.cost for metric in BOARD_METRICS}
    part = "probe_cpu_seconds"
    if predictor is None or by_cost.get(predictor["metric"]) != "agent probes":
        part = "bench_cpu_seconds"
    if predictor is not None and verdict["metric"] == predictor["metric"]:
        part = "verdict_cpu_seconds"

    def median(key: str, among: list[dict[str, Any]] = rows) -> float | None:
        values = [r[key] for r in among if r.get(key) is not None and r.get("agent_seconds")]
        return float(np.median(values)) if values else None

    agent, bench, metric = median("agent_seconds"), median("bench_cpu_seconds"), median(part)
    by_kind = {}
    for kind in sorted({str(r.get("input_kind")) for r in rows}):
        among = [r for r in rows if str(r.get("input_kind")) == kind]
        agent_k, metric_k = median("agent_seconds", among), median(part, among)
        by_kind[kind] = {
            "members": len(among),
            "agent_seconds_median": agent_k,
            "predictor_cpu_seconds_median": metric_k,
            "agent_over_predictor": agent_k / metric_k if agent_k and metric_k else None,
        }
    return {
        "agent_seconds_median": agent,
        "bench_cpu_seconds_median": bench,
        "predictor_cpu_seconds_median": metric,
        "predictor_part": part,
        "dataset_cpu_seconds": verdict["dataset_cpu_seconds"]
        if part == "verdict_cpu_seconds"
        else None,
        "agent_over_bench": agent / bench if agent and bench else None,
        "agent_over_predictor": agent / metric if agent and metric else None,
        "by_input_kind": by_kind,
        "note": "agent seconds: wall time of a member's three seeds trained together on one "
        "core (batched engine); bench: CPU-seconds of one encoder's bench-encoders evaluation; "
        "verdict: CPU-seconds of one encoder's bench-encoders --verdict-only (its latents and "
        "the predictor's probe), the dataset's part (once for any number of encoders) apart",
    }


__all__ = ["agent_result", "bench_rows", "build_board"]
