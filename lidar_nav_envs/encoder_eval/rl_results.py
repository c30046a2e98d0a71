"""RL results beside the encoder benchmark: reading an experiment folder's success rates.

Optional: an experiment folder of :mod:`lidar_nav_envs.experiment` (or a mapping encoder name ->
success rate) adds the agent's *late success* beside each encoder: the experiment's own figure
(:func:`lidar_nav_envs.success.late_success`, a seed's mean success over its last
:data:`~lidar_nav_envs.success.LATE_EPOCHS` evaluations), the mean over the setup's seeds.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs.encoder_eval.errors import BenchmarkError
from lidar_nav_envs.io import read_csv_rows
from lidar_nav_envs.success import LATE_EPOCHS, late_success


def _late_success(path: Path) -> float | None:
    """The late success of one seed's ``evaluations.csv`` (``None`` without an evaluation)."""
    rows = [row for row in read_csv_rows(path) if row.get("success_rate") not in (None, "")]
    if not rows:
        return None
    rows.sort(key=lambda row: int(row["epoch"]))
    return late_success([float(row["success_rate"]) for row in rows])


def _is_control(config: Mapping[str, Any] | None, base: Mapping[str, Any]) -> bool:
    """Whether a setup is a learned pole-blind control (the pole left out of its scans): its
    success is not its encoder's."""
    return not (config or {}).get("target_in_scan", base.get("target_in_scan", True))


def _setup_results(folder: Path, setup: str, config: Mapping[str, Any] | None) -> dict[str, Any]:
    per_seed = {}
    for run in sorted((folder / setup).glob("seed-*")):
        evaluations = run / "evaluations.csv"
        if evaluations.exists():
            success = _late_success(evaluations)
            if success is not None:
                per_seed[run.name] = success
    return {
        "setup": setup,
        "observation": (config or {}).get("observation"),
        "encoder": (config or {}).get("encoder"),
        "success": float(np.mean(list(per_seed.values()))) if per_seed else math.nan,
        "seeds": len(per_seed),
        "per_seed": per_seed,
    }


def _references(folder: Path) -> dict[str, Any]:
    references: dict[str, Any] = {}
    summary = folder / "summary.json"
    if summary.exists():
        references = json.loads(summary.read_text()).get("references", {}) or {}
    if not references:
        for candidate in sorted(folder.glob("*/seed-*/references.json")):
            references = json.loads(candidate.read_text())
            break
    return references


def read_rl_experiment(folder: str | os.PathLike) -> dict[str, Any]:
    """Late success per encoder of an RL experiment (:mod:`lidar_nav_envs.experiment`).

    ``experiment.json`` maps setups to agent configs; a setup whose ``encoder`` is set (e.g.
    ``{"observation": "latent", "encoder": "image-vae-simple-k16"}``, or a setup of one's own
    encoder, ``lidar-nav experiment --setup NAME=ENCODER``) belongs to that encoder spec,
    except a learned pole-blind control (``target_in_scan`` false), whose agent never saw the
    pole.
    A setup's success is the mean over its seeds of their late success, the experiment's
    figure (:func:`~lidar_nav_envs.success.late_success`: the mean ``success_rate`` of the last
    :data:`~lidar_nav_envs.success.LATE_EPOCHS` epochs of
    ``<folder>/<setup>/seed-*/evaluations.csv``). The reference agents come from
    ``summary.json`` (else the first run's ``references.json``).

    Returns:
        ``{"encoders": {encoder: {"setup", "success", "seeds", "per_seed"}}, "setups": {...}
        (all setups, also those without an encoder), "encoder_setups": {NAME: encoder spec}
        (the setups of one's own encoders), "references": {name: {..., "success_rate"}}}``.
        The first setup of an encoder wins where several share one.

    Raises:
        BenchmarkError: ``folder`` has no (readable) ``experiment.json``.
    """
    folder = Path(folder)
    path = folder / "experiment.json"
    if not path.exists():
        raise BenchmarkError(
            f"{path} not found: is {folder} an RL experiment folder (lidar-nav experiment)?"
        )
    try:
        record = json.loads(path.read_text())
        setups = record["setups"]
        base = record.get("base") or {}
        own = {name: entry["encoder"] for name, entry in record.get("encoder_setups", {}).items()}
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as error:
        raise BenchmarkError(f"{path} is not an experiment description: {error}") from error
    results = {setup: _setup_results(folder, setup, config) for setup, config in setups.items()}
    by_encoder: dict[str, dict[str, Any]] = {}
    for setup, entry in results.items():
        if _is_control(setups[setup], base) or not (entry["encoder"] and entry["seeds"]):
            continue
        by_encoder.setdefault(entry["encoder"], entry)
    return {
        "encoders": by_encoder,
        "setups": results,
        "encoder_setups": own,
        "references": _references(folder),
    }


@dataclass(frozen=True)
class RLLookup:
    """The RL results the benchmark shows beside its encoders.

    Attributes:
        by_encoder: ``{encoder label: {"setup", "success", "seeds", "per_seed"}}``; from an
            experiment folder, an encoder's label is its spec, and a setup of one's own encoder
            is also found under its setup name (an encoder object named so).
        references: the reference agents' results (``{name: {"success_rate", ...}}``).
        source: the experiment folder, ``"mapping"``, or ``None`` without RL results.
    """

    by_encoder: dict[str, dict[str, Any]] = field(default_factory=dict)
    references: dict[str, Any] = field(default_factory=dict)
    source: str | None = None

    def entry(self, label: str) -> dict[str, Any] | None:
        """The ``rl`` entry of one encoder's results (``None`` without a result for it)."""
        rl = self.by_encoder.get(label)
        if rl is None:
            return None
        return {"setup": rl["setup"], "seeds": rl["seeds"], "success": rl["success"]}


def rl_lookup(rl_results: str | os.PathLike | Mapping[str, float] | None) -> RLLookup:
    """The :class:`RLLookup` of an experiment folder, a mapping label -> success, or nothing."""
    if rl_results is None:
        return RLLookup()
    if isinstance(rl_results, Mapping):
        entries = {
            str(name): {"setup": None, "success": float(value), "seeds": None, "per_seed": {}}
            for name, value in rl_results.items()
        }
        return RLLookup(entries, {}, "mapping")
    experiment = read_rl_experiment(rl_results)
    by_setup_name = {
        name: experiment["setups"][name]
        for name in experiment["encoder_setups"]
        if experiment["setups"].get(name, {}).get("seeds")
    }
    return RLLookup(
        {**by_setup_name, **experiment["encoders"]}, experiment["references"], str(rl_results)
    )


__all__ = ["LATE_EPOCHS", "RLLookup", "read_rl_experiment", "rl_lookup"]
