"""The board's verdict on one encoder: its agent's late success predicted from its cheap
metrics, with an interval, its place among the board's members, and whether to trust it.

The prediction is the board's calibrated line on its best metric
(:class:`~lidar_nav_envs.board.statistics.Calibration`), its interval the jackknife+ interval
of the line's leave-one-encoder-out fits (90 % coverage, at the board's budget and seeds). It is
*too wide to trust* when the interval is wider than :data:`MAX_TRUSTED_WIDTH`, when the
encoder's metric lies outside the range the board has seen (an extrapolation), or when its
latent is collapsed (no active dimension: every scan gives about the same latent, which the
probes, standardising their inputs, read as if it varied; the agent does not, and on both
boards the one such member learns nothing): then the experiment at the board's budget is the
way to know.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from lidar_nav_envs.board.metrics import metrics_of
from lidar_nav_envs.board.records import Board
from lidar_nav_envs.board.statistics import PREDICTION_COVERAGE

MAX_TRUSTED_WIDTH = 0.3
"""An interval of predicted late success wider than this is too wide to trust."""

EXTRAPOLATION_MARGIN = 0.05
"""A metric this far (as a share of the board's range) outside the board's range counts as
an extrapolation."""


@dataclass(frozen=True)
class Verdict:
    """What the board predicts for one encoder.

    Attributes:
        encoder: its name; metric: the board's predicting metric; value: the encoder's value
            of it (``None`` where its benchmark row lacks it).
        predicted_late_success, interval: the prediction and its ``(low, high)`` (NaN where
            ``value`` is ``None``).
        above, below: the board's members just above and below the prediction (name and late
            success; ``None`` at an end).
        trusted: whether the interval is narrow enough and ``value`` inside the board's range.
        reason: why not, in a few words (``""`` when trusted).
    """

    encoder: str
    metric: str
    value: float | None
    predicted_late_success: float
    interval: tuple[float, float]
    above: tuple[str, float] | None
    below: tuple[str, float] | None
    trusted: bool
    reason: str

    def place(self) -> str:
        """Its place on the board, in words."""
        if math.isnan(self.predicted_late_success):
            return "not placed"
        if self.above and self.below:
            (low, at_low), (high, at_high) = self.below, self.above
            return f"between {low} ({at_low:.2f}) and {high} ({at_high:.2f})"
        if self.above:
            return f"below every member (lowest: {self.above[0]}, {self.above[1]:.2f})"
        if self.below:
            return f"above every member (highest: {self.below[0]}, {self.below[1]:.2f})"
        return "the board has no members"


def verdict(encoder: str, metrics: Mapping[str, float | None], board: Board) -> Verdict:
    """The board's verdict on ``encoder`` whose metrics (flat names,
    :func:`~lidar_nav_envs.board.metrics.metrics_of`) are ``metrics``.

    Raises:
        ValueError: the board has no predictor (fewer than 4 members with agent runs).
    """
    calibration = board.predictor
    if calibration is None:
        raise ValueError("the encoder board has no predictor yet (too few members)")
    value = metrics.get(calibration.metric)
    if value is None or not math.isfinite(value):
        return Verdict(
            encoder, calibration.metric, None, math.nan, (math.nan, math.nan), None, None,
            False, f"its benchmark has no {calibration.metric}",
        )  # fmt: skip
    point, (low, high) = calibration.predict(value)
    ordered = sorted(board.rows, key=lambda row: row.late_success)
    below = [r for r in ordered if r.late_success <= point]
    above = [r for r in ordered if r.late_success > point]
    lo, hi = calibration.metric_range
    margin = EXTRAPOLATION_MARGIN * (hi - lo)
    reasons = []
    if high - low > MAX_TRUSTED_WIDTH:
        reasons.append(f"interval wider than {MAX_TRUSTED_WIDTH:g}")
    if not lo - margin <= value <= hi + margin:
        reasons.append(f"{calibration.metric} {value:.3g} outside the board's [{lo:.3g}, {hi:.3g}]")
    if metrics.get("active_dims") == 0:
        reasons.append("its latent is collapsed (0 active dims: about one input for every scan)")
    return Verdict(
        encoder=encoder,
        metric=calibration.metric,
        value=float(value),
        predicted_late_success=point,
        interval=(low, high),
        above=(above[0].encoder, above[0].late_success) if above else None,
        below=(below[-1].encoder, below[-1].late_success) if below else None,
        trusted=not reasons,
        reason="; ".join(reasons),
    )


def row_verdict(row: Mapping[str, Any], board: Board) -> Verdict:
    """The verdict on one encoder row of ``bench-encoders``' ``results.json``."""
    return verdict(str(row["name"]), metrics_of(row), board)


def verdict_entry(found: Verdict) -> dict[str, Any]:
    """An encoder row's entries for ``results.json``: ``predicted_late_success``,
    ``predicted_interval`` (``[low, high]``) and ``verdict`` (the rest; ``None`` values where
    there is no prediction)."""
    predicted = not math.isnan(found.predicted_late_success)
    return {
        "predicted_late_success": found.predicted_late_success if predicted else None,
        "predicted_interval": list(found.interval) if predicted else None,
        "verdict": {
            "metric": found.metric,
            "value": found.value,
            "place": found.place(),
            "trusted": found.trusted,
            "reason": found.reason,
        },
    }


def board_summary(board: Board) -> dict[str, Any]:
    """``results.json``'s ``board``: what the verdicts stand on."""
    predictor = board.predictor
    return {
        "env_id": board.env_id,
        "members": len(board.rows),
        "budget_steps": board.budget_steps,
        "seeds": list(board.seeds),
        "control_late_success": board.control_late_success,
        "metric": predictor.metric if predictor else None,
        "loo_mean_absolute_error": predictor.loo_mean_absolute_error if predictor else None,
        "coverage": PREDICTION_COVERAGE,
        "max_trusted_width": MAX_TRUSTED_WIDTH,
        "bench": board.record.get("bench"),
    }


def verdict_lines(verdicts: list[Verdict], board: Board) -> list[str]:
    """The terminal's lines for ``verdicts``: each prediction, its place, whether to trust it,
    and the experiment that settles it where not."""
    if not verdicts:
        return []
    lines = [
        f"agent verdict (encoder board: {len(board.rows)} SimpleRoom-v0 encoders, latent-only "
        f"TD3, {board.budget_steps:,} steps x {len(board.seeds)} seeds; learned pole-blind "
        f"control {board.control_late_success:.2f}; predicted from "
        f"{verdicts[0].metric}, 90 % interval; the board's metrics were measured with: "
        f"{board.record.get('bench') or 'lidar-nav bench-encoders'}):"
    ]
    for v in verdicts:
        if math.isnan(v.predicted_late_success):
            lines.append(f"  {v.encoder}: no prediction ({v.reason})")
            continue
        trust = "" if v.trusted else f"; too wide to trust ({v.reason})"
        lines.append(
            f"  {v.encoder}: predicted late success {v.predicted_late_success:.2f} "
            f"[{v.interval[0]:.2f}, {v.interval[1]:.2f}], {v.place()}{trust}"
        )
        if not v.trusted:
            lines.append(
                f"    to know, train its agents at the board's budget: lidar-nav experiment "
                f"--setups learned-pole-blind --setup NAME={v.encoder} --seeds "
                f"{len(board.seeds)} --steps {board.budget_steps} --out runs/NAME"
            )
    return lines


__all__ = [
    "EXTRAPOLATION_MARGIN",
    "MAX_TRUSTED_WIDTH",
    "Verdict",
    "board_summary",
    "row_verdict",
    "verdict",
    "verdict_entry",
    "verdict_lines",
]
