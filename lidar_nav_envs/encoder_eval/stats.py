"""Statistics of per-scan metrics: summaries and Welch's t-test (through scipy).

scipy comes with the ``real`` and ``all`` extras; it is imported when a test is made, so the
rest of the benchmark (and ``import lidar_nav_envs``) works without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lidar_nav_envs.encoder_eval.errors import BenchmarkError

MISSING_SCIPY = (
    "Welch's t-test needs scipy, which is not installed: pip install scipy "
    "(it comes with the 'real' and 'all' extras of lidar-nav-envs)"
)


def require_scipy() -> None:
    """Raise :class:`BenchmarkError` (saying how to install it) when scipy is missing."""
    try:
        import scipy.stats  # noqa: F401
    except ImportError as error:
        raise BenchmarkError(MISSING_SCIPY) from error


@dataclass(frozen=True)
class WelchResult:
    """Welch's unequal-variance t-test of two samples ``a`` and ``b``.

    Attributes:
        t: ``(mean_a - mean_b) / sqrt(var_a / n_a + var_b / n_b)`` (sample variances,
            ``ddof=1``).
        df: the Welch-Satterthwaite degrees of freedom
            ``(var_a/n_a + var_b/n_b)^2 / ((var_a/n_a)^2/(n_a-1) + (var_b/n_b)^2/(n_b-1))``.
        p: the two-sided p-value ``2 * P(T_df > |t|)``.
        mean_a, mean_b: the sample means; n_a, n_b: the sample sizes.
    """

    t: float
    df: float
    p: float
    mean_a: float
    mean_b: float
    n_a: int
    n_b: int


def welch_t_test(a: ArrayLike, b: ArrayLike) -> WelchResult:
    """Welch's t-test (unequal variances, two-sided): ``scipy.stats.ttest_ind(a, b,
    equal_var=False)``.

    NaN values are dropped. Fewer than two values in a sample, or both samples constant with
    equal means, give NaN ``t``, ``df`` and ``p``; both constant with different means give
    ``t = +-inf`` and ``p = 0`` (where scipy would warn and answer NaN).

    Raises:
        BenchmarkError: scipy is not installed (the message says how to install it).
    """
    x = np.asarray(a, dtype=np.float64).ravel()
    y = np.asarray(b, dtype=np.float64).ravel()
    x, y = x[~np.isnan(x)], y[~np.isnan(y)]
    n_a, n_b = len(x), len(y)
    mean_a = float(x.mean()) if n_a else math.nan
    mean_b = float(y.mean()) if n_b else math.nan
    if n_a < 2 or n_b < 2:
        return WelchResult(math.nan, math.nan, math.nan, mean_a, mean_b, n_a, n_b)
    if float(x.var(ddof=1)) / n_a + float(y.var(ddof=1)) / n_b == 0.0:
        difference = mean_a - mean_b
        if difference == 0.0:
            return WelchResult(math.nan, math.nan, math.nan, mean_a, mean_b, n_a, n_b)
        return WelchResult(
            math.copysign(math.inf, difference), math.nan, 0.0, mean_a, mean_b, n_a, n_b
        )
    require_scipy()
    from scipy.stats import ttest_ind

    result = ttest_ind(x, y, equal_var=False)
    return WelchResult(
        float(result.statistic),
        float(result.df),
        float(result.pvalue),
        mean_a,
        mean_b,
        n_a,
        n_b,
    )


def summarize(values: NDArray[np.float64]) -> dict[str, float | int]:
    """``{"mean", "std" (ddof=1), "n"}`` of the non-NaN values (NaN where too few)."""
    finite = values[~np.isnan(values)]
    return {
        "mean": float(finite.mean()) if len(finite) else math.nan,
        "std": float(finite.std(ddof=1)) if len(finite) > 1 else math.nan,
        "n": len(finite),
    }


__all__ = ["MISSING_SCIPY", "WelchResult", "require_scipy", "summarize", "welch_t_test"]
