"""Confidence intervals of evaluation figures (the standard library and numpy only).

- :func:`wilson_interval`: the Wilson score interval of a rate (successes out of trials),
  which stays inside ``[0, 1]`` and keeps its coverage at rates near 0 or 1 and at the small
  episode counts of an evaluation, where the textbook ``p +- z sqrt(p (1 - p) / n)`` fails
  (it collapses to a point at 0 of 20 successes).
- :func:`bootstrap_mean_interval`: the percentile bootstrap interval of a mean (e.g. targets
  per episode, a bounded and skewed count), from a seeded generator, so that one evaluation
  always reports the same interval.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from statistics import NormalDist

import numpy as np

DEFAULT_CONFIDENCE = 0.95
"""The confidence level evaluations report (two-sided)."""

BOOTSTRAP_RESAMPLES = 10_000
"""Resamples of :func:`bootstrap_mean_interval` (the interval's ends move by well under 1 % of
the spread between two seeds at this count)."""


def _check_confidence(confidence: float) -> float:
    confidence = float(confidence)
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return confidence


def normal_quantile(confidence: float = DEFAULT_CONFIDENCE) -> float:
    """``z`` of a two-sided interval at ``confidence``: 1.959964 for 0.95."""
    return NormalDist().inv_cdf(0.5 + _check_confidence(confidence) / 2)


def wilson_interval(
    successes: int, trials: int, *, confidence: float = DEFAULT_CONFIDENCE
) -> tuple[float, float]:
    """The Wilson score interval ``(low, high)`` of the rate ``successes / trials``.

    ``(p + z^2 / 2n +- z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n)`` with ``p`` the
    observed rate, ``n`` the trials and ``z`` the normal quantile of ``confidence``
    (E. B. Wilson, 1927; Newcombe, 1998, method 3). No trials: ``(0.0, 1.0)``, nothing known.
    """
    if int(trials) != trials or trials < 0:
        raise ValueError(f"trials must be a non-negative integer, got {trials!r}")
    if int(successes) != successes or not 0 <= successes <= trials:
        raise ValueError(f"successes must be an integer in [0, trials={trials}], got {successes!r}")
    z = normal_quantile(confidence)
    if trials == 0:
        return 0.0, 1.0
    n, p = float(trials), successes / trials
    centre = p + z * z / (2 * n)
    spread = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    scale = 1 + z * z / n
    low, high = (centre - spread) / scale, (centre + spread) / scale
    # exactly 0 at no successes and 1 at all successes (no rounding just off the end)
    low = 0.0 if successes == 0 else max(low, 0.0)
    high = 1.0 if successes == trials else min(high, 1.0)
    return low, high


def bootstrap_mean_interval(
    values: Sequence[float] | np.ndarray,
    rng: np.random.Generator,
    *,
    confidence: float = DEFAULT_CONFIDENCE,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> tuple[float, float]:
    """The percentile bootstrap interval ``(low, high)`` of the mean of ``values``.

    ``resamples`` means of ``len(values)`` values drawn with replacement (from ``rng``); the
    interval is their ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles. One
    value, or values that are all equal: the value itself at both ends. No values: NaN, NaN.
    """
    confidence = _check_confidence(confidence)
    data = np.asarray(values, dtype=np.float64).ravel()
    if len(data) == 0:
        return math.nan, math.nan
    if np.all(data == data[0]):
        return float(data[0]), float(data[0])
    indices = rng.integers(0, len(data), size=(int(resamples), len(data)))
    means = data[indices].mean(axis=1)
    low, high = np.quantile(means, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(low), float(high)


__all__ = [
    "BOOTSTRAP_RESAMPLES",
    "DEFAULT_CONFIDENCE",
    "bootstrap_mean_interval",
    "normal_quantile",
    "wilson_interval",
]
