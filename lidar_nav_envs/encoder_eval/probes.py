"""Linear probes: what a frozen latent tells about the scene, by ridge regression.

:func:`linear_probe` fits a closed-form ridge regression from the frozen latents (posterior
means) to a probe target on the train split, chooses the ridge strength from
:data:`RIDGE_LAMBDAS` on the validation split (:data:`FALLBACK_LAMBDA` without one), and scores
it on the test split by ``R^2`` and RMSE in the target's unit.

The targets are :data:`PROBE_TARGETS`, a tuple of :class:`ProbeTarget` (a name, how the report
titles it, what it means, and a function from a split to its values): (i) the target pole's
position relative to the robot (2-D, robot frame, metres) and (ii) the distance to the nearest
obstacle, i.e. the smallest valid range of the scan (metres). A new target is one more entry;
the run, the report and the CSV take their columns from the tuple.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lidar_nav_envs.datasets import ScanDataset

FloatArray = NDArray[np.float64]

RIDGE_LAMBDAS = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)
"""The ridge strengths a probe chooses from on the validation split (standardised latents)."""

FALLBACK_LAMBDA = 1e-2
"""The ridge strength of a probe when the dataset has no validation split."""


# -- ridge regression ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class RidgeModel:
    """A ridge regression on standardised inputs: ``predict(x) = ((x - x_mean) / x_scale) @
    weights + intercept``.

    Attributes:
        x_mean, x_scale: the training inputs' mean and standard deviation per feature
            (``ddof=0``; 1 for a constant feature).
        weights: ``(features, outputs)``; intercept: ``(outputs,)``, the training targets' mean.
        ridge_lambda: the penalty it was fitted with.
    """

    x_mean: FloatArray
    x_scale: FloatArray
    weights: FloatArray
    intercept: FloatArray
    ridge_lambda: float

    def predict(self, x: ArrayLike) -> FloatArray:
        """Predictions ``(N, outputs)`` for inputs ``(N, features)``."""
        standard = (np.asarray(x, dtype=np.float64) - self.x_mean) / self.x_scale
        return standard @ self.weights + self.intercept


def fit_ridge(x: ArrayLike, y: ArrayLike, ridge_lambda: float) -> RidgeModel:
    """Closed-form ridge regression with an unpenalised intercept, on standardised inputs.

    Minimises ``(1/n) * sum_i ||y_i - W^T s_i - b||^2 + lambda * ||W||_F^2`` over ``W`` and ``b``
    where ``s_i`` is ``x_i`` standardised with the training mean and std: ``b = mean(y)``,
    ``W = (S^T S + n * lambda * I)^{-1} S^T (y - mean(y))``.

    Args:
        x: inputs ``(n, features)``; y: targets ``(n,)`` or ``(n, outputs)``.
        ridge_lambda: ``lambda >= 0`` (0 only when ``S^T S`` is invertible).
    """
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    ys = ys[:, None] if ys.ndim == 1 else ys
    if xs.ndim != 2 or ys.ndim != 2 or len(xs) != len(ys) or len(xs) == 0:
        raise ValueError(f"x {xs.shape} and y {ys.shape} must be (n, features) and (n, outputs)")
    if ridge_lambda < 0:
        raise ValueError(f"ridge_lambda must be >= 0, got {ridge_lambda}")
    x_mean = xs.mean(axis=0)
    x_scale = xs.std(axis=0)
    x_scale = np.where(x_scale > 1e-12, x_scale, 1.0)
    standard = (xs - x_mean) / x_scale
    intercept = ys.mean(axis=0)
    gram = standard.T @ standard + len(xs) * ridge_lambda * np.eye(xs.shape[1])
    weights = np.linalg.solve(gram, standard.T @ (ys - intercept))
    return RidgeModel(x_mean, x_scale, weights, intercept, float(ridge_lambda))


# -- one probe ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class ProbeResult:
    """A linear probe scored on the test split.

    Attributes:
        r2: ``1 - sum(residual^2) / sum((y - mean_test(y))^2)``, both sums over scans AND
            output dimensions (for the 2-D pole position: the variance-weighted R^2).
        r2_per_output: the same per output dimension (x, y for the pole position).
        rmse: ``sqrt(mean over scans of ||y - y_hat||^2)`` in the target's unit (metres): for
            the pole position the root-mean-square Euclidean position error.
        ridge_lambda: the chosen penalty; lambda_source: ``"validation"`` or ``"fixed"``.
        n_train, n_test: scans used (scans with a NaN target are left out).
    """

    r2: float
    r2_per_output: tuple[float, ...]
    rmse: float
    ridge_lambda: float
    lambda_source: str
    n_train: int
    n_test: int

    def as_dict(self) -> dict[str, Any]:
        """The entry of ``results.json`` (``rmse`` as ``rmse_m``, ``ridge_lambda`` as
        ``lambda``)."""
        return {
            "r2": self.r2,
            "r2_per_output": list(self.r2_per_output),
            "rmse_m": self.rmse,
            "lambda": self.ridge_lambda,
            "lambda_source": self.lambda_source,
            "n_train": self.n_train,
            "n_test": self.n_test,
        }


NO_PROBE = ProbeResult(math.nan, (), math.nan, math.nan, "no target in this dataset", 0, 0)
"""The probe entry of a target the dataset does not have (shown as "–")."""


def has_target(values: np.ndarray) -> bool:
    """Whether any scan has a finite probe target."""
    values = np.asarray(values, dtype=np.float64)
    return bool(np.isfinite(values.reshape(len(values), -1)).all(axis=1).any())


def _finite_rows(x: np.ndarray, y: np.ndarray) -> tuple[FloatArray, FloatArray]:
    ys = np.asarray(y, dtype=np.float64)
    ys = ys[:, None] if ys.ndim == 1 else ys
    keep = np.all(np.isfinite(ys), axis=1)
    return np.asarray(x, dtype=np.float64)[keep], ys[keep]


def _r2(y: FloatArray, prediction: FloatArray) -> tuple[float, tuple[float, ...]]:
    residual = np.square(y - prediction).sum(axis=0)
    total = np.square(y - y.mean(axis=0)).sum(axis=0)
    per_output = tuple(
        float(1.0 - r / t) if t > 0 else math.nan for r, t in zip(residual, total, strict=True)
    )
    overall = float(1.0 - residual.sum() / total.sum()) if total.sum() > 0 else math.nan
    return overall, per_output


def score_prediction(y: FloatArray, prediction: FloatArray) -> tuple[float, float]:
    """``(R^2, RMSE)`` of predictions ``(n, outputs)``: R^2 over all outputs together (see
    :class:`ProbeResult`), RMSE as the root of the mean squared Euclidean error (the target's
    unit)."""
    r2, _ = _r2(y, prediction)
    return r2, float(np.sqrt(np.mean(np.square(prediction - y).sum(axis=1))))


def linear_probe(
    train_x: ArrayLike,
    train_y: ArrayLike,
    test_x: ArrayLike,
    test_y: ArrayLike,
    *,
    validation: tuple[ArrayLike, ArrayLike] | None = None,
    lambdas: Sequence[float] = RIDGE_LAMBDAS,
    fallback_lambda: float = FALLBACK_LAMBDA,
) -> ProbeResult:
    """Fit a ridge probe on the train split and score it on the test split.

    The penalty is the one of ``lambdas`` with the smallest validation mean squared error
    (first on ties) when ``validation = (x, y)`` has rows, else ``fallback_lambda``; the probe
    is fitted on the train rows only. Rows whose target is not finite are left out.
    """
    x_train, y_train = _finite_rows(train_x, train_y)
    x_test, y_test = _finite_rows(test_x, test_y)
    if len(x_train) == 0 or len(x_test) == 0:
        raise ValueError("linear_probe needs at least one train and one test row with a target")
    chosen, source = float(fallback_lambda), "fixed"
    if validation is not None:
        x_val, y_val = _finite_rows(*validation)
        if len(x_val):
            scores = [
                float(np.mean(np.square(fit_ridge(x_train, y_train, lam).predict(x_val) - y_val)))
                for lam in lambdas
            ]
            chosen, source = float(lambdas[int(np.argmin(scores))]), "validation"
    model = fit_ridge(x_train, y_train, chosen)
    prediction = model.predict(x_test)
    _, per_output = _r2(y_test, prediction)
    r2, rmse = score_prediction(y_test, prediction)
    return ProbeResult(r2, per_output, rmse, chosen, source, len(x_train), len(x_test))


# -- the probe targets --------------------------------------------------------------------------


def nearest_obstacle_distance(ranges: ArrayLike, max_range: float = math.inf) -> FloatArray:
    """The smallest valid range of each scan (metres), float64 ``(N,)``.

    A beam is valid when its range is finite, ``> 0`` (0.0 marks no return) and ``<=
    max_range``; a scan without any valid beam gets NaN.
    """
    r = np.asarray(ranges, dtype=np.float64)
    valid = np.isfinite(r) & (r > 0.0) & (r <= max_range)
    nearest = np.where(valid, r, np.inf).min(axis=-1)
    return np.where(np.isfinite(nearest), nearest, np.nan)


def pole_position(dataset: ScanDataset) -> FloatArray:
    """The target pole's centre in the robot frame (x forward, y left; metres), ``(N, 2)``."""
    return np.asarray(dataset.target_relative, dtype=np.float64)


def nearest_obstacle(dataset: ScanDataset) -> FloatArray:
    """The nearest-obstacle distance of each scan (metres), ``(N,)``."""
    return nearest_obstacle_distance(dataset.ranges, dataset.lidar_config().max_range)


@dataclass(frozen=True)
class ProbeTarget:
    """One thing the probes try to read from the latents.

    Attributes:
        name: the key: results carry ``probe_<name>`` (JSON) and ``probe_<name>_*`` (CSV).
        heading: how the report's table titles it (``"probe <heading> R²"``).
        caption: how the report's notes name it (``"<caption>: <definition>."``).
        definition: what it is, its frame and unit (``metric_definitions["probe_<name>"]``).
        values: ``values(split) -> (N,)`` or ``(N, outputs)`` float64 (NaN where unknown).
    """

    name: str
    heading: str
    caption: str
    definition: str
    values: Callable[[ScanDataset], FloatArray]

    @property
    def key(self) -> str:
        """``probe_<name>``: the entry of an encoder's results."""
        return f"probe_{self.name}"


PROBE_TARGETS: tuple[ProbeTarget, ...] = (
    ProbeTarget(
        name="target",
        heading="pole",
        caption="Pole",
        definition=(
            "the target pole's centre in the robot frame (x, y metres); R^2 variance-weighted "
            "over x and y; RMSE = root-mean-square Euclidean position error (m)"
        ),
        values=pole_position,
    ),
    ProbeTarget(
        name="obstacle",
        heading="nearest-obstacle",
        caption="Nearest obstacle",
        definition="distance to the nearest obstacle = smallest valid range of the scan (m)",
        values=nearest_obstacle,
    ),
)
"""The probe targets, in the order of the report's columns."""


def probe_targets(
    splits: Mapping[str, ScanDataset], targets: Sequence[ProbeTarget] = PROBE_TARGETS
) -> dict[str, dict[str, FloatArray]]:
    """``{split name: {target name: values}}`` of every split and target."""
    return {
        split: {target.name: target.values(dataset) for target in targets}
        for split, dataset in splits.items()
    }


def probe_latents(
    latents: Mapping[str, np.ndarray],
    values: Mapping[str, Mapping[str, FloatArray]],
    targets: Sequence[ProbeTarget] = PROBE_TARGETS,
) -> dict[str, ProbeResult]:
    """Every target's probe of one encoder: ``{target name: result}``.

    ``latents`` and ``values`` are keyed by split (``"train"``, ``"test"`` and optionally
    ``"validation"``, which then chooses the ridge strength). A target without any finite value
    in the train or the test split (e.g. no pole in recorded real scans) gets :data:`NO_PROBE`.
    """
    results = {}
    for target in targets:
        train, test = values["train"][target.name], values["test"][target.name]
        if not has_target(train) or not has_target(test):
            results[target.name] = NO_PROBE
            continue
        validation = (
            (latents["validation"], values["validation"][target.name])
            if "validation" in latents
            else None
        )
        results[target.name] = linear_probe(
            latents["train"], train, latents["test"], test, validation=validation
        )
    return results


__all__ = [
    "FALLBACK_LAMBDA",
    "NO_PROBE",
    "PROBE_TARGETS",
    "RIDGE_LAMBDAS",
    "ProbeResult",
    "ProbeTarget",
    "RidgeModel",
    "fit_ridge",
    "has_target",
    "linear_probe",
    "nearest_obstacle",
    "nearest_obstacle_distance",
    "pole_position",
    "probe_latents",
    "probe_targets",
    "score_prediction",
]
