"""The board's statistics over a population of encoders: rank correlations with bootstrap
intervals, how surely the seeds rank the members alike, and a calibrated predictor of the
agent's late success with a jackknife+ interval.

Everything here works on plain arrays (one value per encoder); scipy computes the rank
correlations (it comes with the ``real`` and ``all`` extras), numpy the bootstrap, the line and
its intervals, so a verdict (:meth:`Calibration.predict`) needs no scipy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from lidar_nav_envs.seeds import BOARD_BOOTSTRAP

MISSING_SCIPY = (
    "the board's rank correlations need scipy: pip install 'lidar-nav-envs[all]' (or scipy)"
)

BOOTSTRAP_RESAMPLES = 2_000
"""Resamples of the encoders for each correlation's interval."""

CONFIDENCE = 0.95
"""The correlations' bootstrap interval."""

PREDICTION_COVERAGE = 0.9
"""The predictor's jackknife+ interval is built for this coverage (at least ``1 - 2 alpha``
guaranteed, about ``1 - alpha`` in practice; Barber et al. 2021)."""


@dataclass(frozen=True)
class RankCorrelation:
    """Spearman's rho and Kendall's tau of one metric against the agent's late success over
    ``n`` encoders, with a percentile bootstrap interval of rho (the encoders resampled with
    replacement, pairs kept together; seeded by :data:`~lidar_nav_envs.seeds.BOARD_BOOTSTRAP`)."""

    metric: str
    spearman: float
    ci: tuple[float, float]
    kendall: float
    n: int


def _finite_pairs(x: ArrayLike, y: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"expected two 1-d arrays of one length, got {x.shape} and {y.shape}")
    keep = np.isfinite(x) & np.isfinite(y)
    return x[keep], y[keep]


def rank_correlation(metric: str, x: ArrayLike, y: ArrayLike, *, seed: int = 0) -> RankCorrelation:
    """Spearman's rho, its bootstrap interval and Kendall's tau of ``x`` against ``y``; NaN
    pairs are left out (an encoder without the metric); fewer than 4 pairs give NaNs."""
    try:
        from scipy import stats
    except ImportError as error:
        raise ImportError(MISSING_SCIPY) from error

    x, y = _finite_pairs(x, y)
    if len(x) < 4 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return RankCorrelation(metric, math.nan, (math.nan, math.nan), math.nan, len(x))
    rho = float(stats.spearmanr(x, y).statistic)
    tau = float(stats.kendalltau(x, y).statistic)
    rng = np.random.default_rng([seed, BOARD_BOOTSTRAP])
    draws = rng.integers(0, len(x), size=(BOOTSTRAP_RESAMPLES, len(x)))
    rhos = _resampled_spearman(x[draws], y[draws], stats.rankdata)
    alpha = (1.0 - CONFIDENCE) / 2.0
    low, high = np.quantile(rhos[np.isfinite(rhos)], [alpha, 1.0 - alpha])
    return RankCorrelation(metric, rho, (float(low), float(high)), tau, len(x))


@dataclass(frozen=True)
class SeedReliability:
    """How surely the board's seeds rank its members alike: ``between_seeds``, the mean
    Spearman's rho over the pairs of seeds of the members' late success; ``of_mean``, the
    reliability of the mean over ``seeds`` seeds (Spearman-Brown: ``k r / (1 + (k - 1) r)``);
    ``ceiling``, ``sqrt(of_mean)``, about the highest rank correlation any metric can reach
    with the board's late success (the seeds' noise attenuates every correlation by it)."""

    between_seeds: float
    of_mean: float
    ceiling: float
    seeds: int
    members: int

    def seeds_for(self, ceiling: float) -> int | None:
        """How many seeds per member would lift :attr:`ceiling` to ``ceiling`` (in (0, 1)):
        the Spearman-Brown prophecy of ``between_seeds`` solved for the number of seeds;
        ``None`` where the seeds do not rank the members alike at all (``between_seeds`` <= 0
        or NaN: no number of seeds would)."""
        if not 0.0 < ceiling < 1.0:
            raise ValueError(f"ceiling must lie in (0, 1), got {ceiling!r}")
        r = self.between_seeds
        if not math.isfinite(r) or r <= 0.0:
            return None
        wanted = ceiling**2
        return max(1, math.ceil(wanted * (1.0 - r) / (r * (1.0 - wanted)) - 1e-9))


def seed_reliability(late_success_per_seed: ArrayLike) -> SeedReliability:
    """:class:`SeedReliability` of a ``(members, seeds)`` array of late success (at least 2
    seeds and 4 members; NaN figures where the seeds rank nothing: a member's seeds all alike
    everywhere)."""
    try:
        from scipy import stats
    except ImportError as error:
        raise ImportError(MISSING_SCIPY) from error

    values = np.asarray(late_success_per_seed, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] < 2 or values.shape[0] < 4:
        raise ValueError(
            f"seed reliability needs (members >= 4, seeds >= 2) late successes, got {values.shape}"
        )
    members, k = values.shape
    pairs = [
        float(stats.spearmanr(values[:, i], values[:, j]).statistic)
        for i in range(k)
        for j in range(i + 1, k)
        if np.ptp(values[:, i]) > 0 and np.ptp(values[:, j]) > 0
    ]
    r = float(np.mean(pairs)) if pairs else math.nan
    if math.isfinite(r) and 1.0 + (k - 1) * r <= 0.0:  # the seeds rank the members opposite
        return SeedReliability(r, math.nan, 0.0, k, members)
    of_mean = k * r / (1.0 + (k - 1) * r) if math.isfinite(r) else math.nan
    ceiling = math.sqrt(max(of_mean, 0.0)) if math.isfinite(of_mean) else math.nan
    return SeedReliability(r, of_mean, ceiling, k, members)


def _resampled_spearman(xs: np.ndarray, ys: np.ndarray, rankdata) -> np.ndarray:
    """Spearman's rho of each row pair of ``xs``, ``ys`` ``(resamples, n)``: the Pearson
    correlation of their average ranks (scipy's ``spearmanr``, row by row at once); NaN where
    a row is constant (a resample of one value has no rank correlation)."""
    rx, ry = rankdata(xs, axis=1), rankdata(ys, axis=1)
    rx -= rx.mean(axis=1, keepdims=True)
    ry -= ry.mean(axis=1, keepdims=True)
    spread = np.sqrt((rx * rx).sum(axis=1) * (ry * ry).sum(axis=1))
    constant = (np.ptp(xs, axis=1) == 0) | (np.ptp(ys, axis=1) == 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.clip((rx * ry).sum(axis=1) / spread, -1.0, 1.0)
    return np.where(constant, np.nan, rho)


def _fit_line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least squares ``y = slope * x + intercept``."""
    slope, intercept = np.polyfit(x, y, 1)
    return float(slope), float(intercept)


@dataclass(frozen=True)
class Calibration:
    """Late success predicted from one metric: a straight line fitted by least squares over
    the board's encoders, clipped to ``[0, 1]``, with a jackknife+ interval.

    Attributes:
        metric: the metric's name (a key of a board row's ``metrics``).
        slope, intercept: the line fitted on every encoder.
        loo_lines: the ``(slope, intercept)`` fitted without each encoder in turn.
        loo_residuals: ``|late success - leave-one-out prediction|`` of each encoder.
        metric_range: the smallest and largest value of the metric on the board (a
            prediction outside it is an extrapolation).
    """

    metric: str
    slope: float
    intercept: float
    loo_lines: tuple[tuple[float, float], ...]
    loo_residuals: tuple[float, ...]
    metric_range: tuple[float, float]

    @property
    def loo_mean_absolute_error(self) -> float:
        """The mean of :attr:`loo_residuals`: the predictor's error on an encoder it did not
        see."""
        return float(np.mean(self.loo_residuals))

    def predict(self, value: float) -> tuple[float, tuple[float, float]]:
        """``(predicted late success, (low, high))`` for an encoder whose metric is ``value``:
        the line's value, and the jackknife+ interval at :data:`PREDICTION_COVERAGE` (each
        leave-one-out line's value minus / plus its own residual, their quantiles), all in
        ``[0, 1]``."""
        value = float(value)
        point = float(np.clip(self.slope * value + self.intercept, 0.0, 1.0))
        lines = np.asarray(self.loo_lines, dtype=np.float64)
        residuals = np.asarray(self.loo_residuals, dtype=np.float64)
        centres = np.clip(lines[:, 0] * value + lines[:, 1], 0.0, 1.0)
        n = len(residuals)
        alpha = 1.0 - PREDICTION_COVERAGE
        rank = min(n, math.ceil((1.0 - alpha) * (n + 1)))
        low = np.sort(centres - residuals)[n - rank]
        high = np.sort(centres + residuals)[rank - 1]
        return point, (float(np.clip(low, 0.0, 1.0)), float(np.clip(high, 0.0, 1.0)))


def calibrate(metric: str, x: ArrayLike, y: ArrayLike) -> Calibration:
    """Fit :class:`Calibration` of late success ``y`` on metric ``x`` (NaN pairs left out;
    at least 4 encoders)."""
    x, y = _finite_pairs(x, y)
    if len(x) < 4:
        raise ValueError(f"calibrating on {metric!r} needs at least 4 encoders, got {len(x)}")
    lines, residuals = [], []
    for i in range(len(x)):
        keep = np.arange(len(x)) != i
        slope, intercept = _fit_line(x[keep], y[keep])
        lines.append((slope, intercept))
        residuals.append(abs(float(y[i]) - float(np.clip(slope * x[i] + intercept, 0.0, 1.0))))
    slope, intercept = _fit_line(x, y)
    return Calibration(
        metric=metric,
        slope=slope,
        intercept=intercept,
        loo_lines=tuple(lines),
        loo_residuals=tuple(residuals),
        metric_range=(float(x.min()), float(x.max())),
    )


def selection_loo_error(
    metrics: dict[str, ArrayLike], y: ArrayLike, *, seed: int = 0
) -> tuple[float, list[str]]:
    """The leave-one-encoder-out error of the whole recipe, the metric's choice included: for
    each encoder, the metric is chosen on the others as the board chooses it
    (:func:`best_metric` of their :func:`rank_correlation`, ``seed`` its bootstrap's), its line
    fitted on them, and the encoder predicted; returns the mean absolute error (encoders with
    a finite prediction) and the metric chosen for each encoder (``""`` where none)."""
    y = np.asarray(y, dtype=np.float64)
    columns = {name: np.asarray(values, dtype=np.float64) for name, values in metrics.items()}
    errors, chosen = [], []
    for i in range(len(y)):
        keep = np.arange(len(y)) != i
        found = [rank_correlation(name, x[keep], y[keep], seed=seed) for name, x in columns.items()]
        if not any(math.isfinite(c.spearman) for c in found):
            chosen.append("")
            continue
        name = best_metric(found).metric
        if not math.isfinite(columns[name][i]):
            chosen.append("")
            continue
        x, ys = _finite_pairs(columns[name][keep], y[keep])
        slope, intercept = _fit_line(x, ys)
        prediction = float(np.clip(slope * columns[name][i] + intercept, 0.0, 1.0))
        errors.append(abs(float(y[i]) - prediction))
        chosen.append(name)
    return (float(np.mean(errors)) if errors else math.nan), chosen


def mean_loo_error(late_success: ArrayLike) -> float:
    """The leave-one-encoder-out mean absolute error of the predictor that knows no metric:
    each member's late success predicted by the other members' mean. The error a calibrated
    predictor has to beat (on a board whose members' agents differ little, a small error
    says little)."""
    values = np.asarray(late_success, dtype=np.float64)
    if values.ndim != 1 or len(values) < 2:
        raise ValueError(f"mean_loo_error needs two or more late successes, got {values.shape}")
    others = (values.sum() - values) / (len(values) - 1)
    return float(np.mean(np.abs(values - others)))


def best_metric(correlations: Sequence[RankCorrelation]) -> RankCorrelation:
    """The metric whose interval's lower bound of ``|rho|`` is highest (the one most surely
    tied to the agent), ties broken by ``|rho|``."""
    usable = [c for c in correlations if math.isfinite(c.spearman)]
    if not usable:
        raise ValueError("no metric has a finite rank correlation with the agent")

    def lower_bound(c: RankCorrelation) -> float:
        return c.ci[0] if c.spearman >= 0 else -c.ci[1]

    return max(usable, key=lambda c: (lower_bound(c), abs(c.spearman)))
