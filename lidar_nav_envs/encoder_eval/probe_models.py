"""The agent probes' learners, in numpy: ridge and logistic regression with their penalty chosen
by grouped cross-validation, a small MLP, and the AUC.

Every fit is deterministic: closed forms and Newton's method, and an MLP whose initial weights
and batch order come from a generator the caller passes in (never a global one). Inputs are
standardised with the fit rows' mean and standard deviation.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lidar_nav_envs.encoder_eval.probes import RIDGE_LAMBDAS, fit_ridge

FloatArray = NDArray[np.float64]

LOGISTIC_LAMBDAS = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)
"""The L2 penalties (on standardised features) a logistic probe chooses from by cross-validation."""

MLP_HIDDEN = (64, 64)
"""The small MLP's hidden layers (ReLU)."""

MLP_EPOCHS = 300
"""At most this many passes over the fit rows; the best validation epoch's weights are kept."""

MLP_PATIENCE = 30
"""Epochs without a better validation loss after which the MLP stops."""

MLP_BATCH = 256
MLP_LEARNING_RATE = 1e-3
MLP_WEIGHT_DECAY = 1e-4
"""Adam's step size and the L2 penalty on the MLP's weights (not its biases)."""


def auc(labels: ArrayLike, scores: ArrayLike) -> float:
    """The area under the ROC curve: the probability that a random positive scores above a
    random negative, ties counting one half (the Mann-Whitney U over ``n+ * n-``); NaN when
    one class is absent."""
    y = np.asarray(labels, dtype=bool).ravel()
    s = np.asarray(scores, dtype=np.float64).ravel()
    positives, negatives = s[y], np.sort(s[~y])
    if len(positives) == 0 or len(negatives) == 0:
        return math.nan
    below = np.searchsorted(negatives, positives, side="left")
    up_to = np.searchsorted(negatives, positives, side="right")
    return float((below + up_to).sum() / (2.0 * len(positives) * len(negatives)))


def standardiser(x: FloatArray) -> Callable[[ArrayLike], FloatArray]:
    """``f(v) = (v - mean(x)) / std(x)`` per column (a constant column is only centred)."""
    mean, scale = x.mean(axis=0), x.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    return lambda v: (np.asarray(v, dtype=np.float64) - mean) / scale


def cross_validate(
    folds: NDArray[np.int64],
    penalties: Sequence[float],
    loss: Callable[[NDArray[np.bool_], NDArray[np.bool_], float], float],
) -> float:
    """The penalty of ``penalties`` with the smallest mean held-out loss over the folds
    (``folds``: one fold number per fit row, the rows of an episode in one fold; first on ties).
    ``loss(train_rows, held_out_rows, penalty)`` fits on one mask and scores on the other."""
    numbers = np.unique(folds)
    means = [
        float(np.mean([loss(folds != k, folds == k, penalty) for k in numbers]))
        for penalty in penalties
    ]
    return float(penalties[int(np.argmin(means))])


def ridge_cv(
    x: FloatArray, y: FloatArray, folds: NDArray[np.int64], lambdas: Sequence[float] = RIDGE_LAMBDAS
) -> float:
    """The ridge penalty (:func:`~lidar_nav_envs.encoder_eval.probes.fit_ridge`) of the
    smallest cross-validated mean squared error."""

    def loss(train: NDArray[np.bool_], held: NDArray[np.bool_], penalty: float) -> float:
        prediction = fit_ridge(x[train], y[train], penalty).predict(x[held])
        return float(np.mean(np.square(prediction - y[held]).sum(axis=1)))

    return cross_validate(folds, lambdas, loss)


# -- logistic regression ---------------------------------------------------------------------


def _log_loss(logits: FloatArray, y: FloatArray) -> float:
    """Mean binary cross-entropy of ``logits`` against labels ``y`` in {0, 1} (stable)."""
    return float(np.mean(np.logaddexp(0.0, logits) - y * logits))


def _sigmoid(logits: FloatArray) -> FloatArray:
    return np.exp(-np.logaddexp(0.0, -logits))


@dataclass(frozen=True, eq=False)
class LogisticModel:
    """``logit(x) = standardise(x) @ weights + intercept``; ``penalty``: its L2 strength."""

    standardise: Callable[[ArrayLike], FloatArray]
    weights: FloatArray
    intercept: float
    penalty: float

    def logits(self, x: ArrayLike) -> FloatArray:
        return self.standardise(x) @ self.weights + self.intercept


def fit_logistic(
    x: ArrayLike, y: ArrayLike, penalty: float, *, iterations: int = 100
) -> LogisticModel:
    """L2-penalised logistic regression by damped Newton steps: minimises
    ``mean(log(1 + e^l) - y l) + penalty * ||w||^2`` with ``l = s @ w + b`` (``s``: the inputs
    standardised; the intercept is not penalised)."""
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64).ravel()
    if xs.ndim != 2 or len(xs) != len(ys) or len(xs) == 0:
        raise ValueError(f"x {xs.shape} and y {ys.shape} must be (n, features) and (n,)")
    standardise = standardiser(xs)
    design = np.hstack([standardise(xs), np.ones((len(xs), 1))])
    penalised = np.r_[np.full(xs.shape[1], 2.0 * penalty), 0.0]
    w = np.zeros(design.shape[1])

    def objective(v: FloatArray) -> float:
        return _log_loss(design @ v, ys) + 0.5 * float(penalised @ np.square(v))

    current = objective(w)
    for _ in range(iterations):
        p = _sigmoid(design @ w)
        gradient = design.T @ (p - ys) / len(ys) + penalised * w
        hessian = (design * (p * (1 - p))[:, None]).T @ design / len(ys) + np.diag(penalised)
        step = np.linalg.solve(hessian + 1e-10 * np.eye(len(w)), gradient)
        size = 1.0
        while size > 1e-6 and objective(w - size * step) > current:
            size /= 2
        w, previous = w - size * step, current
        current = objective(w)
        if previous - current < 1e-12:
            break
    return LogisticModel(standardise, w[:-1], float(w[-1]), float(penalty))


def logistic_cv(
    x: FloatArray,
    y: FloatArray,
    folds: NDArray[np.int64],
    penalties: Sequence[float] = LOGISTIC_LAMBDAS,
) -> float:
    """The logistic penalty of the smallest cross-validated mean cross-entropy."""

    def loss(train: NDArray[np.bool_], held: NDArray[np.bool_], penalty: float) -> float:
        return _log_loss(fit_logistic(x[train], y[train], penalty).logits(x[held]), y[held])

    return cross_validate(folds, penalties, loss)


# -- the small MLP ---------------------------------------------------------------------------

MLPLoss = Literal["squared", "logistic"]


@dataclass(frozen=True, eq=False)
class MLPModel:
    """A trained MLP: ``predict(x)`` gives the outputs (logits for the logistic loss);
    ``epochs``: the epoch whose weights it kept."""

    standardise: Callable[[ArrayLike], FloatArray]
    layers: tuple[tuple[FloatArray, FloatArray], ...]
    epochs: int

    def predict(self, x: ArrayLike) -> FloatArray:
        return _forward(self.layers, self.standardise(x))[-1]


def _forward(layers: Sequence[tuple[FloatArray, FloatArray]], x: FloatArray) -> list[FloatArray]:
    """The activations of every layer, the input first and the (linear) output last."""
    out = [x]
    for i, (w, b) in enumerate(layers):
        z = out[-1] @ w + b
        out.append(z if i == len(layers) - 1 else np.maximum(z, 0.0))
    return out


def _loss(output: FloatArray, y: FloatArray, kind: MLPLoss) -> float:
    if kind == "squared":
        return float(np.mean(np.square(output - y).sum(axis=1)))
    return _log_loss(output, y)


def fit_mlp(
    x: ArrayLike,
    y: ArrayLike,
    validation: tuple[ArrayLike, ArrayLike],
    *,
    loss: MLPLoss,
    rng: np.random.Generator,
    hidden: Sequence[int] = MLP_HIDDEN,
    epochs: int = MLP_EPOCHS,
) -> MLPModel:
    """A small MLP (:data:`MLP_HIDDEN`, ReLU) trained with Adam (:data:`MLP_LEARNING_RATE`,
    batches of :data:`MLP_BATCH`, L2 :data:`MLP_WEIGHT_DECAY` on the weights) on ``(x, y)``;
    the weights of the epoch with the smallest ``validation`` loss are kept, training stops
    after :data:`MLP_PATIENCE` epochs without a better one. ``loss``: ``"squared"`` (summed
    over the outputs) or ``"logistic"`` (``y`` in {0, 1}, one output). ``rng`` draws the
    initial weights (He-uniform, zero biases) and the batch order."""
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    ys = ys[:, None] if ys.ndim == 1 else ys
    vy = np.asarray(validation[1], dtype=np.float64)
    vy = vy[:, None] if vy.ndim == 1 else vy
    standardise = standardiser(xs)
    sx, vx = standardise(xs), standardise(validation[0])
    widths = [xs.shape[1], *hidden, ys.shape[1]]
    bounds = [math.sqrt(6.0 / fan_in) for fan_in in widths[:-1]]
    layers = [
        (rng.uniform(-bound, bound, (fan_in, fan_out)), np.zeros(fan_out))
        for bound, (fan_in, fan_out) in zip(bounds, itertools.pairwise(widths), strict=True)
    ]
    moments = [[np.zeros_like(p) for p in layer] for layer in layers]
    squares = [[np.zeros_like(p) for p in layer] for layer in layers]
    best, best_epoch, kept, t = _loss(_forward(layers, vx)[-1], vy, loss), 0, list(layers), 0
    for epoch in range(1, epochs + 1):
        order = rng.permutation(len(sx))
        for first in range(0, len(sx), MLP_BATCH):
            rows = order[first : first + MLP_BATCH]
            grads = _gradients(layers, sx[rows], ys[rows], loss)
            t += 1
            layers = _adam(layers, grads, moments, squares, t)
        error = _loss(_forward(layers, vx)[-1], vy, loss)
        if error < best:
            best, best_epoch, kept = error, epoch, list(layers)
        elif epoch - best_epoch >= MLP_PATIENCE:
            break
    return MLPModel(standardise, tuple(kept), best_epoch)


def _gradients(
    layers: Sequence[tuple[FloatArray, FloatArray]], x: FloatArray, y: FloatArray, loss: MLPLoss
) -> list[tuple[FloatArray, FloatArray]]:
    activations = _forward(layers, x)
    output = activations[-1]
    delta = (2.0 * (output - y) if loss == "squared" else _sigmoid(output) - y) / len(x)
    grads: list[tuple[FloatArray, FloatArray]] = []
    for i in range(len(layers) - 1, -1, -1):
        w, _ = layers[i]
        grads.append((activations[i].T @ delta + MLP_WEIGHT_DECAY * w, delta.sum(axis=0)))
        if i:
            delta = (delta @ w.T) * (activations[i] > 0)
    return grads[::-1]


Layers = list[tuple[FloatArray, FloatArray]]


def _adam(
    layers: Layers,
    grads: Layers,
    moments: list[list[FloatArray]],
    squares: list[list[FloatArray]],
    t: int,
    beta1: float = 0.9,
    beta2: float = 0.999,
) -> Layers:
    """One Adam step (:data:`MLP_LEARNING_RATE`) of every layer; ``moments`` and ``squares``
    (the first and second moment estimates) are updated in place; ``t``: the step, from 1."""
    updated: Layers = []
    for layer, grad, m, v in zip(layers, grads, moments, squares, strict=True):
        new = []
        for j, (p, g) in enumerate(zip(layer, grad, strict=True)):
            m[j] = beta1 * m[j] + (1 - beta1) * g
            v[j] = beta2 * v[j] + (1 - beta2) * g * g
            m_hat, v_hat = m[j] / (1 - beta1**t), v[j] / (1 - beta2**t)
            new.append(p - MLP_LEARNING_RATE * m_hat / (np.sqrt(v_hat) + 1e-8))
        updated.append((new[0], new[1]))
    return updated


__all__ = [
    "LOGISTIC_LAMBDAS",
    "MLP_EPOCHS",
    "MLP_HIDDEN",
    "MLP_PATIENCE",
    "LogisticModel",
    "MLPModel",
    "auc",
    "cross_validate",
    "fit_logistic",
    "fit_mlp",
    "logistic_cv",
    "ridge_cv",
    "standardiser",
]
