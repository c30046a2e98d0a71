"""The board as a file: ``board.json`` and its rows.

``board.json`` holds (issue-stable keys, read by :func:`read_board`):

- ``budget_steps``: env steps per seed of every member's agent; ``seeds``: their seeds;
  ``env_id``; ``agent``: how the agents were trained and scored;
- ``control``: the control at the same budget (its late success; ``what`` it is: the learned
  pole-blind control on SimpleRoom-v0);
- ``encoders``: one row per member: ``encoder`` (its name), ``spec`` (what ``--encoders``
  takes), ``late_success`` (mean over the seeds), ``late_success_per_seed``, ``seeds``,
  ``auc`` (the mean success over all evaluations, the area under the success curve scaled to
  ``[0, 1]``), ``agent_seconds`` (one core, all seeds), ``bench_cpu_seconds``, ``metrics``
  (name -> value, :data:`~lidar_nav_envs.board.metrics.BOARD_METRICS`);
- ``correlations``: one row per metric: ``metric``, ``spearman``, ``ci`` (``[low, high]``,
  bootstrap 95 % over encoders), ``kendall``, ``n`` (encoders with the metric; ``null``
  figures where fewer than 4 have it);
- ``seed_reliability``: how surely the seeds rank the members alike (``between_seeds``,
  ``of_mean``, ``ceiling``: about the highest rank correlation a metric can reach;
  ``seeds_for_ceiling``: how many seeds per member would lift the ceiling to 0.9;
  :func:`~lidar_nav_envs.board.statistics.seed_reliability`);
- ``predictor``: the calibrated line on the best metric, its leave-one-out lines and
  residuals (what :mod:`~lidar_nav_envs.board.verdict` predicts with);
- ``commands``: how each member and its agents were made.

The package carries a copy (:data:`PACKAGED_BOARD`), so ``bench-encoders`` gives its verdict
from an installed wheel.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lidar_nav_envs.board.statistics import Calibration

PACKAGED_BOARD = Path(__file__).with_name("board.json")
"""The board the package carries (a copy of the repository's ``results/board/board.json``)."""

BOARD_FORMAT = 1
"""The version of ``board.json``'s layout."""


class BoardError(ValueError):
    """A board file that is missing or is not a board (the message names it)."""


@dataclass(frozen=True)
class BoardRow:
    """One member of the board: its agent's late success beside its cheap metrics."""

    encoder: str
    spec: str
    late_success: float
    late_success_per_seed: tuple[float, ...]
    auc: float
    agent_seconds: float | None
    bench_cpu_seconds: float | None
    metrics: dict[str, float | None]

    @property
    def seeds(self) -> int:
        """How many seeds its late success averages."""
        return len(self.late_success_per_seed)


@dataclass(frozen=True)
class Board:
    """A read ``board.json``: the rows, the correlations and the predictor."""

    budget_steps: int
    seeds: tuple[int, ...]
    env_id: str
    control_late_success: float
    rows: tuple[BoardRow, ...]
    correlations: tuple[dict[str, Any], ...]
    predictor: Calibration | None
    record: dict[str, Any]

    def row(self, encoder: str) -> BoardRow | None:
        """The member named ``encoder``, if it is on the board."""
        return next((row for row in self.rows if row.encoder == encoder), None)


def _calibration(entry: dict[str, Any] | None) -> Calibration | None:
    if not entry:
        return None
    return Calibration(
        metric=entry["metric"],
        slope=float(entry["slope"]),
        intercept=float(entry["intercept"]),
        loo_lines=tuple((float(a), float(b)) for a, b in entry["loo_lines"]),
        loo_residuals=tuple(float(r) for r in entry["loo_residuals"]),
        metric_range=(float(entry["metric_range"][0]), float(entry["metric_range"][1])),
    )


def calibration_entry(calibration: Calibration) -> dict[str, Any]:
    """``board.json``'s ``predictor`` for ``calibration``."""
    return {
        "metric": calibration.metric,
        "slope": calibration.slope,
        "intercept": calibration.intercept,
        "loo_mean_absolute_error": calibration.loo_mean_absolute_error,
        "metric_range": list(calibration.metric_range),
        "loo_lines": [list(line) for line in calibration.loo_lines],
        "loo_residuals": list(calibration.loo_residuals),
    }


def board_from_record(record: dict[str, Any], *, source: str = "board.json") -> Board:
    """A :class:`Board` of a parsed ``board.json`` (``source`` names it in errors)."""
    try:
        rows = tuple(
            BoardRow(
                encoder=row["encoder"],
                spec=row.get("spec", row["encoder"]),
                late_success=float(row["late_success"]),
                late_success_per_seed=tuple(float(v) for v in row["late_success_per_seed"]),
                auc=float(row["auc"]),
                agent_seconds=row.get("agent_seconds"),
                bench_cpu_seconds=row.get("bench_cpu_seconds"),
                metrics=dict(row["metrics"]),
            )
            for row in record["encoders"]
        )
        return Board(
            budget_steps=int(record["budget_steps"]),
            seeds=tuple(int(s) for s in record["seeds"]),
            env_id=str(record["env_id"]),
            control_late_success=float(record["control"]["late_success"]),
            rows=rows,
            correlations=tuple(record["correlations"]),
            predictor=_calibration(record.get("predictor")),
            record=record,
        )
    except (KeyError, TypeError, ValueError, IndexError) as error:
        raise BoardError(
            f"{source} is not an encoder board ({type(error).__name__}: {error})"
        ) from None


def read_board(path: str | os.PathLike | None = None) -> Board:
    """The board in ``path`` (default: :data:`PACKAGED_BOARD`).

    Raises:
        BoardError: the file is missing or is not a board.
    """
    path = Path(path) if path is not None else PACKAGED_BOARD
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise BoardError(f"cannot read the encoder board {path}: {error}") from error
    return board_from_record(record, source=str(path))


__all__ = [
    "BOARD_FORMAT",
    "PACKAGED_BOARD",
    "Board",
    "BoardError",
    "BoardRow",
    "board_from_record",
    "calibration_entry",
    "read_board",
]
