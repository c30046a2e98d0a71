"""Benchmarking encoders on a scan dataset: reconstruction, linear probes, RL results.

:func:`bench_encoders` compares any number of encoders (bundled names, ``"module:attribute"``,
protocol objects, torch modules; see :mod:`lidar_nav_envs.encoders`) on one collected dataset
(:mod:`lidar_nav_envs.datasets`) and writes ``results.md``, ``results.csv``, ``results.json``,
``reconstructions.png`` and ``errors.png`` into an output folder. numpy only; torch is imported
only where a torch model runs.

Reconstruction metrics (the paper's section "Reconstruction Error" and its Table of FP, FN, MSE)
------------------------------------------------------------------------------------------------
Per test scan, the TRUE local image is ``occupancy_images(true ranges)`` (bool, ``H x W``; the
paper's 320 x 320 pixels over 20 m x 20 m, True = occupied). The latent that is decoded is the
posterior MEAN ``z = mean(q(z|x))`` (not a sample of the posterior), so the metrics measure the
decoder's generative model at the encoder's best guess. Two reconstructions are made from it:

- a SAMPLE of the generative model: for the image VAE an independent Bernoulli draw of every
  pixel with probability ``sigmoid(logits)`` (a seeded numpy generator); for the raw-range VAE
  one Gaussian draw of every beam's range (a seeded torch generator), drawn into an image with
  :func:`~lidar_nav_envs.preprocessing.occupancy_images` (draws ``<= 0`` or above the image's
  ``max_range`` are invalid beams and dropped, as for a real scan);
- the EXPECTATION of the generative model: for the image VAE the per-pixel probabilities
  ``sigmoid(logits)`` (float in ``[0, 1]``); for the raw-range VAE the decoder's mean ranges
  drawn into a (binary) image.

Then, per scan (counts of pixels; summed over the whole image, not averaged):

- ``FP = sum(sample & ~truth)``: pixels occupied in the sample but free in the true image;
- ``FN = sum(~sample & truth)``: pixels free in the sample but occupied in the true image;
- ``MSE = sum((expectation - truth) ** 2)`` over all ``H x W`` pixels: a per-image SUM of
  squared errors (pixels^2 units, i.e. a count for binary images), which is what the paper's
  160-620 values are (a mean over 102,400 pixels would be ~0.002-0.006).

Encoders other than the bundled :class:`~lidar_nav_envs.models.ImageVAE` and
:class:`~lidar_nav_envs.models.RangeVAE` (directly or in a
:class:`~lidar_nav_envs.models.TorchEncoder`) fill these columns through an optional method
``reconstruct(inputs, rng) -> (sample_images, expected_images)``: ``inputs`` is the batch
``encode`` gets, ``rng`` a seeded :class:`numpy.random.Generator`, ``sample_images`` bool
``(N, H, W)`` and ``expected_images`` float ``(N, H, W)`` in the true image's geometry (the
encoder's ``image_config`` if it has one, else the benchmark's, 320 x 320 by default); it should
decode its posterior mean as well. Encoders with neither get empty reconstruction columns.

Over the test split every metric gets its mean and sample standard deviation (``ddof=1``), and
every pair of encoders :func:`welch_t_test` (Welch's unequal-variance t-test, as the paper).

Linear probes
-------------
:func:`linear_probe`: ridge regression (closed form) from the frozen latents (posterior means)
to (i) the target pole's position relative to the robot (2-D, robot frame, metres) and (ii) the
distance to the nearest obstacle, i.e. the smallest valid range of the scan (metres). Fit on the
train split, the ridge strength chosen from :data:`RIDGE_LAMBDAS` on the validation split
(:data:`FALLBACK_LAMBDA` without one), scored on the test split by ``R^2`` and RMSE in metres.

RL results
----------
Optional: an experiment folder of :mod:`lidar_nav_envs.experiment` (or a mapping encoder name ->
final success rate) adds the agent's success rate and ``(success - pole_blind) / (oracle -
pole_blind)`` (the reference agents' success rates, when known) beside each encoder.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lidar_nav_envs._validation import check_integer
from lidar_nav_envs.datasets import PRESETS, DatasetError, ScanDataset, load_split, read_manifest
from lidar_nav_envs.encoders import Encoder, _is_torch_module, encode_checked, resolve_encoder
from lidar_nav_envs.io import write_figure, write_json, write_text
from lidar_nav_envs.preprocessing import (
    DEFAULT_IMAGE_CONFIG,
    OccupancyImageConfig,
    occupancy_images,
)
from lidar_nav_envs.sensor import LidarConfig

__all__ = [
    "DEFAULT_BATCH_SIZE",
    "FALLBACK_LAMBDA",
    "RECONSTRUCTION_METRICS",
    "RIDGE_LAMBDAS",
    "BenchmarkError",
    "EncoderError",
    "ProbeResult",
    "ReconstructionResult",
    "RidgeModel",
    "WelchResult",
    "bench_encoders",
    "encode_dataset",
    "fit_ridge",
    "linear_probe",
    "nearest_obstacle_distance",
    "read_rl_experiment",
    "reconstruction_errors",
    "reconstruction_metrics",
    "regularized_incomplete_beta",
    "resolve_dataset",
    "results_markdown",
    "student_t_sf",
    "welch_t_test",
]

DEFAULT_BATCH_SIZE = 64
"""Scans per encoder/decoder call. The image VAE's decoder holds about 17 MB of activations per
320 x 320 image, about 1.1 GB for a batch of 64."""

RECONSTRUCTION_METRICS = ("fp", "fn", "mse")
"""Per-scan reconstruction metrics (see the module docstring for their exact definitions)."""

RIDGE_LAMBDAS = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)
"""The ridge strengths a probe chooses from on the validation split (standardised latents)."""

FALLBACK_LAMBDA = 1e-2
"""The ridge strength of a probe when the dataset has no validation split."""

FIGURE_SCANS = 3
"""Test scans shown in ``reconstructions.png``."""

PROBE_TARGETS = ("target", "obstacle")
"""Probe targets: the pole position (2-D, robot frame) and the nearest-obstacle distance."""


class BenchmarkError(ValueError):
    """A benchmark input (encoder, RL results folder) is unusable; the message names it."""


class EncoderError(BenchmarkError):
    """An encoder cannot be loaded or does not fit the dataset (the message names both)."""


FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


# -- reconstruction metrics -------------------------------------------------------------------


def reconstruction_errors(
    truth: ArrayLike, sample: ArrayLike, expected: ArrayLike
) -> dict[str, FloatArray]:
    """Per-image FP, FN and MSE of reconstructions against true occupancy images.

    Args:
        truth: the true images, bool ``(N, H, W)`` (or ``(H, W)``), True = occupied.
        sample: a sample of the generative model, bool (or 0/1) of the same shape.
        expected: the generative model's expectation (per-pixel occupancy probabilities, or a
            binary image), float of the same shape.

    Returns:
        ``{"fp", "fn", "mse"}``, each float64 ``(N,)``: ``fp = sum(sample & ~truth)`` and
        ``fn = sum(~sample & truth)`` (pixel counts), ``mse = sum((expected - truth) ** 2)``
        (a SUM over all ``H x W`` pixels per image, as the paper's MSE; not a mean).

    Raises:
        ValueError: the shapes differ, ``sample`` is not binary, or ``expected`` is not finite.
    """
    true = np.asarray(truth)
    drawn = np.asarray(sample)
    expectation = np.asarray(expected, dtype=np.float32)
    if true.ndim == 2:
        true, drawn, expectation = true[None], drawn[None], expectation[None]
    if not (true.shape == drawn.shape == expectation.shape) or true.ndim != 3:
        raise ValueError(
            f"truth {true.shape}, sample {drawn.shape} and expected {expectation.shape} must "
            "share one shape (N, H, W)"
        )
    true = _as_binary(true, "truth")
    drawn = _as_binary(drawn, "sample")
    if not np.all(np.isfinite(expectation)):
        raise ValueError("expected images must be finite")
    fp = np.count_nonzero(drawn & ~true, axis=(1, 2)).astype(np.float64)
    fn = np.count_nonzero(~drawn & true, axis=(1, 2)).astype(np.float64)
    squared = np.square(expectation - true.astype(np.float32))
    mse = squared.sum(axis=(1, 2), dtype=np.float64)
    return {"fp": fp, "fn": fn, "mse": mse}


def _as_binary(images: np.ndarray, label: str) -> BoolArray:
    if images.dtype == np.bool_:
        return images
    if not np.all((images == 0) | (images == 1)):
        raise ValueError(f"{label} images must be binary (bool or 0/1)")
    return images.astype(np.bool_)


Reconstructor = Callable[
    [np.ndarray, np.ndarray, np.random.Generator], tuple[np.ndarray, np.ndarray]
]
"""``(inputs, latent_mean, rng) -> (sample bool (N, H, W), expected float (N, H, W))``."""


def _vae_reconstructor(
    encoder: Encoder, lidar: LidarConfig, image_config: OccupancyImageConfig, seed: int
) -> tuple[Reconstructor, str] | None:
    """The decoder-based reconstruction of a bundled VAE architecture, if ``encoder`` is one."""
    module = getattr(encoder, "module", encoder)
    if not _is_torch_module(module):
        return None
    import torch

    from lidar_nav_envs.models.vae import ImageVAE, RangeVAE

    if not isinstance(module, (ImageVAE, RangeVAE)):
        return None
    device = getattr(encoder, "device", None)
    if device is None:
        first = next(module.parameters(), None)
        device = first.device if first is not None else torch.device("cpu")
    module.eval()

    def latent(mean: np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(mean, dtype=np.float32)).to(device)

    if isinstance(module, ImageVAE):

        def image_vae(inputs, mean, rng):
            with torch.inference_mode():
                probabilities = module.reconstruction_probabilities(latent(mean))
            expected = probabilities[:, 0].float().cpu().numpy()
            sample = rng.random(expected.shape, dtype=np.float32) < expected
            return sample, expected

        return image_vae, "image VAE decoder: Bernoulli sample / pixel probabilities"

    generator = torch.Generator(device="cpu").manual_seed(int(seed))

    def range_vae(inputs, mean, rng):
        with torch.inference_mode():
            z = latent(mean)
            drawn = module.reconstruct_ranges(z, sample=True, generator=generator)
            mean_ranges = module.reconstruct_ranges(z, sample=False)
        sample = occupancy_images(drawn.float().cpu().numpy(), lidar, image_config)
        expected = occupancy_images(mean_ranges.float().cpu().numpy(), lidar, image_config)
        return sample, expected.astype(np.float32)

    return range_vae, "range VAE decoder: Gaussian range sample / mean ranges, drawn as images"


def _find_reconstruct(encoder: Encoder) -> Callable[..., Any] | None:
    for owner in (encoder, getattr(encoder, "module", None)):
        method = getattr(owner, "reconstruct", None) if owner is not None else None
        if callable(method):
            return method
    return None


def _user_reconstructor(encoder: Encoder, label: str) -> tuple[Reconstructor, str] | None:
    method = _find_reconstruct(encoder)
    if method is None:
        return None

    def user(inputs, mean, rng):
        result = method(inputs, rng)
        if not (isinstance(result, tuple) and len(result) == 2):
            raise EncoderError(
                f"encoder {label!r}: reconstruct(inputs, rng) must return a tuple "
                "(sample_images, expected_images)"
            )
        return np.asarray(result[0]), np.asarray(result[1], dtype=np.float32)

    return user, "encoder.reconstruct(inputs, rng)"


@dataclass(frozen=True, eq=False)
class ReconstructionResult:
    """What :func:`reconstruction_metrics` measured on one split.

    Attributes:
        latents: the posterior means, float32 ``(N, latent_dim)``.
        errors: ``{"fp", "fn", "mse"}`` float64 ``(N,)`` per scan (see
            :func:`reconstruction_errors`), or ``None`` for an encoder without a decoder.
        method: how the reconstruction was made (``None`` without one).
        image_config: the geometry of the true images.
        kept: ``{scan index: (truth, sample)}`` bool images of the scans asked for in ``keep``.
    """

    latents: np.ndarray
    errors: dict[str, FloatArray] | None
    method: str | None
    image_config: OccupancyImageConfig
    kept: dict[int, tuple[BoolArray, BoolArray]]


def _batches(n: int, batch_size: int) -> list[slice]:
    return [slice(start, min(start + batch_size, n)) for start in range(0, n, batch_size)]


def _progress(items: Sequence[Any], enabled: bool, description: str) -> Iterable[Any]:
    if not enabled:
        return items
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return items
    return tqdm(items, desc=description, unit="batch", leave=False, dynamic_ncols=True)


def _pipeline(encoder: Any, lidar: LidarConfig):
    from lidar_nav_envs.wrappers.latent import LatentPipeline

    return LatentPipeline(encoder, lidar)


def _truth_config(encoder: Encoder, pipeline: Any, default: OccupancyImageConfig):
    if pipeline.image_config is not None:
        return pipeline.image_config
    own = getattr(encoder, "image_config", None)
    return own if isinstance(own, OccupancyImageConfig) else default


def reconstruction_metrics(
    encoder: Any,
    dataset: ScanDataset,
    *,
    image_config: OccupancyImageConfig = DEFAULT_IMAGE_CONFIG,
    batch_size: int = DEFAULT_BATCH_SIZE,
    seed: int = 0,
    keep: Sequence[int] = (),
    progress: bool = False,
    label: str | None = None,
) -> ReconstructionResult:
    """Posterior means and per-scan FP, FN, MSE of one encoder on one split.

    Args:
        encoder: anything :func:`~lidar_nav_envs.encoders.resolve_encoder` takes.
        dataset: the split (its ``lidar`` draws the images).
        image_config: the true images' geometry for range encoders without an
            ``image_config`` (image encoders use their own, as the wrappers do).
        batch_size: scans per encoder and decoder call.
        seed: seeds the numpy generator (Bernoulli pixel samples, ``reconstruct``'s ``rng``)
            and the torch generator (Gaussian range samples); the same seed gives the same result.
        keep: scan indices whose true and sampled images are returned (for figures).
        progress: show a tqdm bar over the batches.
        label: the encoder's name in error messages.

    Returns:
        A :class:`ReconstructionResult` (``errors`` is ``None`` for an encoder without a
        decoder or ``reconstruct``).
    """
    check_integer("reconstruction_metrics", "batch_size", batch_size, low=1)
    lidar = dataset.lidar_config()
    pipeline = _pipeline(encoder, lidar)
    resolved = pipeline.encoder
    label = label or type(resolved).__name__
    truth_config = _truth_config(resolved, pipeline, image_config)
    rng = np.random.default_rng([int(seed), 0xBE7C])
    found = _vae_reconstructor(resolved, lidar, truth_config, seed) or _user_reconstructor(
        resolved, label
    )
    reconstruct, method = found if found is not None else (None, None)
    keep_set = set(int(i) for i in keep)
    latents, kept = [], {}
    errors: dict[str, list[FloatArray]] = {name: [] for name in RECONSTRUCTION_METRICS}
    for part in _progress(
        _batches(len(dataset), batch_size), progress, f"reconstruct {label} ({dataset.split})"
    ):
        scans = dataset.ranges[part]
        inputs = pipeline.inputs(scans)
        mean, _ = encode_checked(resolved, inputs)
        latents.append(mean)
        if reconstruct is None:
            continue
        truth = (
            inputs
            if pipeline.image_config is not None
            else occupancy_images(scans, lidar, truth_config)
        )
        sample, expected = reconstruct(inputs, mean, rng)
        if sample.shape != truth.shape or expected.shape != truth.shape:
            raise EncoderError(
                f"encoder {label!r} reconstructed images of shape {sample.shape} (sample) and "
                f"{expected.shape} (expectation), but the true images have {truth.shape} "
                f"({truth_config})"
            )
        try:
            batch_errors = reconstruction_errors(truth, sample, expected)
        except ValueError as error:
            raise EncoderError(f"encoder {label!r}: {error}") from error
        for name, values in batch_errors.items():
            errors[name].append(values)
        for index in range(part.start, part.stop):
            if index in keep_set:
                kept[index] = (
                    np.array(truth[index - part.start], dtype=np.bool_),
                    _as_binary(np.asarray(sample[index - part.start]), "sample").copy(),
                )
    k = int(resolved.latent_dim)
    return ReconstructionResult(
        latents=np.concatenate(latents) if latents else np.zeros((0, k), np.float32),
        errors=None if reconstruct is None else {n: np.concatenate(v) for n, v in errors.items()},
        method=method,
        image_config=truth_config,
        kept=kept,
    )


def encode_dataset(
    encoder: Any,
    dataset: ScanDataset,
    *,
    batch_size: int = DEFAULT_BATCH_SIZE,
    progress: bool = False,
    label: str | None = None,
) -> np.ndarray:
    """The posterior means of a split's scans, float32 ``(N, latent_dim)``, in batches."""
    pipeline = _pipeline(encoder, dataset.lidar_config())
    label = label or type(pipeline.encoder).__name__
    parts = [
        encode_checked(pipeline.encoder, pipeline.inputs(dataset.ranges[part]))[0]
        for part in _progress(
            _batches(len(dataset), batch_size), progress, f"encode {label} ({dataset.split})"
        )
    ]
    k = int(pipeline.encoder.latent_dim)
    return np.concatenate(parts) if parts else np.zeros((0, k), np.float32)


# -- statistics -------------------------------------------------------------------------------

_CF_MAX_ITERATIONS = 100_000
_CF_EPSILON = 1e-16
_TINY = 1e-300


def _beta_continued_fraction(a: float, b: float, x: float) -> float:
    """The continued fraction of ``I_x(a, b)`` (modified Lentz), for ``x < (a+1)/(a+b+2)``."""
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c = 1.0
    d = 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > _TINY else _TINY)
    h = d
    for m in range(1, _CF_MAX_ITERATIONS + 1):
        m2 = 2 * m
        for numerator in (
            m * (b - m) * x / ((qam + m2) * (a + m2)),
            -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)),
        ):
            d = 1.0 + numerator * d
            d = 1.0 / (d if abs(d) > _TINY else _TINY)
            c = 1.0 + numerator / c
            c = c if abs(c) > _TINY else _TINY
            delta = d * c
            h *= delta
        if abs(delta - 1.0) < _CF_EPSILON:
            return h
    raise ArithmeticError(f"incomplete beta continued fraction did not converge (a={a}, b={b})")


def regularized_incomplete_beta(a: float, b: float, x: float, *, complement: float | None = None):
    """The regularised incomplete beta function ``I_x(a, b)`` for ``a, b > 0``, ``0 <= x <= 1``.

    ``I_x(a, b) = B(x; a, b) / B(a, b)``, evaluated by its continued fraction (Numerical Recipes
    ``betacf``, modified Lentz) on whichever of ``x`` and ``1 - x`` converges, using
    ``I_x(a, b) = 1 - I_{1-x}(b, a)``. ``complement`` may pass ``1 - x`` computed without
    cancellation (e.g. ``t^2 / (df + t^2)``). Relative accuracy about 1e-14 for moderate
    ``a, b`` (the ``log B(a, b)`` prefactor loses a few digits for ``a, b`` ~ 1e5).
    """
    if not (a > 0 and b > 0):
        raise ValueError(f"a and b must be positive, got a={a}, b={b}")
    y = 1.0 - x if complement is None else complement
    if not (0.0 <= x <= 1.0 and 0.0 <= y <= 1.0):
        raise ValueError(f"x must be in [0, 1], got {x}")
    if x == 0.0:
        return 0.0
    if y == 0.0:
        return 1.0
    log_front = (
        math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log(y)
    )
    front = math.exp(log_front)
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _beta_continued_fraction(a, b, x) / a
    return 1.0 - front * _beta_continued_fraction(b, a, y) / b


def student_t_sf(t: float, df: float) -> float:
    """``P(T > t)`` for Student's t distribution with ``df > 0`` (real) degrees of freedom.

    ``sf(t) = 0.5 * I_{df / (df + t^2)}(df / 2, 1 / 2)`` for ``t >= 0`` and ``1 - sf(-t)``
    below; ``df = inf`` gives the standard normal's. NaN in, NaN out.
    """
    if math.isnan(t) or math.isnan(df):
        return math.nan
    if df <= 0:
        raise ValueError(f"df must be positive, got {df}")
    if math.isinf(df):
        return 0.5 * math.erfc(t / math.sqrt(2.0))
    if math.isinf(t):
        return 0.0 if t > 0 else 1.0
    t2 = t * t
    tail = 0.5 * regularized_incomplete_beta(
        0.5 * df, 0.5, df / (df + t2), complement=t2 / (df + t2)
    )
    return tail if t >= 0 else 1.0 - tail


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
    """Welch's t-test (unequal variances, two-sided), as ``scipy.stats.ttest_ind(a, b,
    equal_var=False)`` but without scipy.

    NaN values are dropped. Fewer than two values in a sample, or both samples constant with
    equal means, give NaN ``t``, ``df`` and ``p``; both constant with different means give
    ``t = +-inf`` and ``p = 0``.
    """
    x = np.asarray(a, dtype=np.float64).ravel()
    y = np.asarray(b, dtype=np.float64).ravel()
    x, y = x[~np.isnan(x)], y[~np.isnan(y)]
    n_a, n_b = len(x), len(y)
    mean_a = float(x.mean()) if n_a else math.nan
    mean_b = float(y.mean()) if n_b else math.nan
    if n_a < 2 or n_b < 2:
        return WelchResult(math.nan, math.nan, math.nan, mean_a, mean_b, n_a, n_b)
    se_a = float(x.var(ddof=1)) / n_a
    se_b = float(y.var(ddof=1)) / n_b
    total = se_a + se_b
    difference = mean_a - mean_b
    if total == 0.0:
        if difference == 0.0:
            return WelchResult(math.nan, math.nan, math.nan, mean_a, mean_b, n_a, n_b)
        return WelchResult(
            math.copysign(math.inf, difference), math.nan, 0.0, mean_a, mean_b, n_a, n_b
        )
    t = difference / math.sqrt(total)
    df = total * total / (se_a * se_a / (n_a - 1) + se_b * se_b / (n_b - 1))
    t2 = t * t
    # Two-sided p = 2 * sf(|t|) = I_{df/(df+t^2)}(df/2, 1/2).
    p = regularized_incomplete_beta(0.5 * df, 0.5, df / (df + t2), complement=t2 / (df + t2))
    return WelchResult(t, df, min(1.0, p), mean_a, mean_b, n_a, n_b)


def _summary(values: FloatArray) -> dict[str, float | int]:
    finite = values[~np.isnan(values)]
    return {
        "mean": float(finite.mean()) if len(finite) else math.nan,
        "std": float(finite.std(ddof=1)) if len(finite) > 1 else math.nan,
        "n": len(finite),
    }


# -- linear probes ----------------------------------------------------------------------------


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


NO_PROBE = ProbeResult(math.nan, (), math.nan, math.nan, "no target in this dataset", 0, 0)
"""The probe entry of a target the dataset does not have (shown as "–")."""


def _has_target(values: np.ndarray) -> bool:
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
    r2, per_output = _r2(y_test, prediction)
    rmse = float(np.sqrt(np.mean(np.square(prediction - y_test).sum(axis=1))))
    return ProbeResult(r2, per_output, rmse, chosen, source, len(x_train), len(x_test))


def nearest_obstacle_distance(ranges: ArrayLike, max_range: float = math.inf) -> FloatArray:
    """The smallest valid range of each scan (metres), float64 ``(N,)``.

    A beam is valid when its range is finite, ``> 0`` (0.0 marks no return) and ``<=
    max_range``; a scan without any valid beam gets NaN.
    """
    r = np.asarray(ranges, dtype=np.float64)
    valid = np.isfinite(r) & (r > 0.0) & (r <= max_range)
    nearest = np.where(valid, r, np.inf).min(axis=-1)
    return np.where(np.isfinite(nearest), nearest, np.nan)


def _probe_targets(dataset: ScanDataset) -> dict[str, FloatArray]:
    return {
        "target": np.asarray(dataset.target_relative, dtype=np.float64),
        "obstacle": nearest_obstacle_distance(dataset.ranges, dataset.lidar_config().max_range),
    }


# -- RL results -------------------------------------------------------------------------------


def _final_success(path: Path) -> float | None:
    with path.open() as handle:
        rows = [row for row in csv.DictReader(handle) if row.get("success_rate") not in (None, "")]
    if not rows:
        return None
    last = max(rows, key=lambda row: int(row["epoch"]))
    return float(last["success_rate"])


def read_rl_experiment(folder: str | os.PathLike) -> dict[str, Any]:
    """Final success rates per encoder of an RL experiment (:mod:`lidar_nav_envs.experiment`).

    ``experiment.json`` maps setups to agent configs; a setup whose ``encoder`` is set (e.g.
    ``{"observation": "latent", "encoder": "image-vae-simple-k16"}``) belongs to that encoder.
    A setup's success is the mean over its seeds of the last evaluation's ``success_rate``
    (the row with the highest epoch of ``<folder>/<setup>/seed-*/evaluations.csv``). The
    reference agents come from ``summary.json`` (else the first run's ``references.json``).

    Returns:
        ``{"encoders": {encoder: {"setup", "success", "seeds", "per_seed"}}, "setups": {...}
        (all setups, also those without an encoder), "references": {name: {...,
        "success_rate"}}}``. The first setup of an encoder wins where several share one.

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
        setups = json.loads(path.read_text())["setups"]
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        raise BenchmarkError(f"{path} is not an experiment description: {error}") from error
    results: dict[str, dict[str, Any]] = {}
    for setup, config in setups.items():
        per_seed = {}
        for run in sorted((folder / setup).glob("seed-*")):
            evaluations = run / "evaluations.csv"
            if evaluations.exists():
                success = _final_success(evaluations)
                if success is not None:
                    per_seed[run.name] = success
        results[setup] = {
            "setup": setup,
            "observation": (config or {}).get("observation"),
            "encoder": (config or {}).get("encoder"),
            "success": float(np.mean(list(per_seed.values()))) if per_seed else math.nan,
            "seeds": len(per_seed),
            "per_seed": per_seed,
        }
    references: dict[str, Any] = {}
    summary = folder / "summary.json"
    if summary.exists():
        references = json.loads(summary.read_text()).get("references", {}) or {}
    if not references:
        for candidate in sorted(folder.glob("*/seed-*/references.json")):
            references = json.loads(candidate.read_text())
            break
    by_encoder: dict[str, dict[str, Any]] = {}
    for entry in results.values():
        if entry["encoder"] and entry["seeds"] and entry["encoder"] not in by_encoder:
            by_encoder[entry["encoder"]] = entry
    return {"encoders": by_encoder, "setups": results, "references": references}


def _relative_success(success: float, references: Mapping[str, Any]) -> float:
    def rate(name: str) -> float:
        value = references.get(name, {})
        return (
            float(value.get("success_rate", math.nan)) if isinstance(value, Mapping) else math.nan
        )

    blind, oracle = rate("pole-blind"), rate("scripted-oracle")
    if not (oracle > blind) or math.isnan(success):
        return math.nan
    return (success - blind) / (oracle - blind)


# -- the benchmark ----------------------------------------------------------------------------


def resolve_dataset(spec: str | os.PathLike) -> Path:
    """A dataset folder from a path or a preset name.

    An existing path is used as it is; ``"simple"`` or ``"cluttered"`` (the presets of
    :mod:`lidar_nav_envs.datasets`) that is not a path means ``data/<name>`` relative to the
    working directory.

    Raises:
        DatasetError: a preset's folder holds no dataset (the message says how to collect it).
    """
    path = Path(spec)
    if path.exists() or str(spec) not in PRESETS:
        return path
    folder = Path("data") / str(spec)
    if not (folder / "manifest.json").exists():
        raise DatasetError(
            f"dataset {str(spec)!r} means the preset's folder {folder} (relative to "
            f"{Path.cwd()}), which holds no dataset; collect it first: "
            f"lidar-nav collect --preset {spec} --out {folder}"
        )
    return folder


def _label(spec: Any, used: set[str]) -> str:
    if isinstance(spec, str):
        label = spec
    else:
        name = getattr(spec, "name", None)
        metadata = getattr(spec, "metadata", None)
        if not isinstance(name, str) and isinstance(metadata, Mapping):
            name = metadata.get("name")
        label = name if isinstance(name, str) and name else type(spec).__name__
    unique, count = label, 2
    while unique in used:
        unique, count = f"{label}#{count}", count + 1
    used.add(unique)
    return unique


def _resolve(spec: Any, label: str) -> Encoder:
    try:
        return resolve_encoder(spec)
    except KeyError as error:
        message = error.args[0] if error.args else str(error)
        raise KeyError(
            f"encoder {label!r}: {message} (or name one as 'package.module:attribute')"
        ) from error
    except (ValueError, TypeError, ImportError) as error:
        raise EncoderError(f"encoder {label!r}: {error}") from error


def _check_fit(encoder: Encoder, label: str, dataset: ScanDataset, folder: Path) -> None:
    lidar = dataset.lidar_config()
    kind = encoder.input_kind
    beams = getattr(encoder, "num_beams", None)
    if kind == "ranges" and beams is not None and int(beams) != lidar.num_beams:
        raise EncoderError(
            f"encoder {label!r} takes range scans of {beams} beams, but the dataset {folder} "
            f"has {lidar.num_beams}-beam scans; benchmark it on a dataset from its own lidar"
        )
    try:
        pipeline = _pipeline(encoder, lidar)
        encode_checked(pipeline.encoder, pipeline.inputs(dataset.ranges[:2]))
    except (ValueError, TypeError, RuntimeError) as error:
        raise EncoderError(
            f"encoder {label!r} (input {kind!r}) does not fit the dataset {folder} "
            f"({lidar.num_beams} beams): {error}"
        ) from error


def _subset(dataset: ScanDataset, max_scans: int | None, seed: int, salt: int) -> ScanDataset:
    if max_scans is None or len(dataset) <= max_scans:
        return dataset
    rng = np.random.default_rng([seed, 0x5CA9, salt])
    index = np.sort(rng.choice(len(dataset), size=max_scans, replace=False))
    return replace(
        dataset,
        ranges=dataset.ranges[index],
        poses=dataset.poses[index],
        target_relative=dataset.target_relative[index],
        room=dataset.room[index],
        trajectory=dataset.trajectory[index],
        step=dataset.step[index],
    )


def _load_splits(folder: Path, max_scans: int | None, seed: int):
    manifest = read_manifest(folder)
    test = load_split(folder, "test")
    train = load_split(folder, "train")
    validation = load_split(folder, "validation") if manifest["splits"].get("validation") else None
    return (
        _subset(train, max_scans, seed, 0),
        None if validation is None else _subset(validation, max_scans, seed, 1),
        _subset(test, max_scans, seed, 2),
    )


def _rl_lookup(
    rl_results: str | os.PathLike | Mapping[str, float] | None,
) -> tuple[dict[str, dict[str, Any]], dict[str, Any], str | None]:
    if rl_results is None:
        return {}, {}, None
    if isinstance(rl_results, Mapping):
        entries = {
            str(name): {"setup": None, "success": float(value), "seeds": None, "per_seed": {}}
            for name, value in rl_results.items()
        }
        return entries, {}, "mapping"
    experiment = read_rl_experiment(rl_results)
    return experiment["encoders"], experiment["references"], str(rl_results)


def bench_encoders(
    dataset_folder: str | os.PathLike,
    encoders: Sequence[Any],
    out_dir: str | os.PathLike,
    *,
    max_scans: int | None = None,
    rl_results: str | os.PathLike | Mapping[str, float] | None = None,
    seed: int = 0,
    batch_size: int = DEFAULT_BATCH_SIZE,
    image_config: OccupancyImageConfig = DEFAULT_IMAGE_CONFIG,
    progress: bool = True,
    command: str | None = None,
) -> dict[str, Any]:
    """Benchmark encoders on a dataset's splits and write the results into ``out_dir``.

    Per encoder: the reconstruction metrics FP, FN, MSE on the test split (mean and sample std
    over its scans; see the module docstring for their exact definitions), the linear probes
    (pole position, nearest-obstacle distance: fit on train, lambda chosen on validation,
    scored on test), and where given the RL agent's final success rate; between every pair of
    encoders Welch's t-test per reconstruction metric.

    Args:
        dataset_folder: a folder made by ``lidar-nav collect`` (or a preset name, see
            :func:`resolve_dataset`); it needs train and test splits.
        encoders: bundled model names, ``"module:attribute"`` strings, protocol objects or
            torch modules. Strings label themselves; objects by their ``name`` attribute or
            class name.
        out_dir: created if needed; ``results.md``, ``results.csv``, ``results.json``,
            ``reconstructions.png`` and ``errors.png`` are written (atomically) into it.
        max_scans: at most this many scans per split (a seeded random subset), for quick runs.
        rl_results: an RL experiment folder (:func:`read_rl_experiment`) or a mapping encoder
            label -> final success rate.
        seed: seeds the subsets, the reconstruction samples and the figure's scans.
        batch_size: scans per encoder/decoder call.
        image_config: the true images' geometry for range encoders (image encoders use their
            own ``image_config``); the paper's 320 x 320 pixels over 20 m by default.
        progress: tqdm bars over the batches (on stderr); nothing is printed otherwise.
        command: the command line that ran the benchmark, recorded in the results.

    Returns:
        The content of ``results.json`` (NaN as ``None``): ``dataset``, ``encoders`` (one entry
        per encoder), ``welch``, ``rl``, ``metric_definitions``, ``per_scan``, ``files``.

    Raises:
        KeyError: an unknown bundled model name (the message lists the bundled models).
        EncoderError: an encoder cannot be imported or does not fit the dataset (input kind,
            beam count, image shape), naming it.
        DatasetError: the dataset is missing, damaged, or lacks a train or test split.
        BenchmarkError: ``rl_results`` is not an experiment folder.
    """
    check_integer("bench_encoders", "seed", seed, low=0, high=2**63 - 1)
    check_integer("bench_encoders", "batch_size", batch_size, low=1)
    if max_scans is not None:
        check_integer("bench_encoders", "max_scans", max_scans, low=2)
    if len(encoders) == 0:
        raise ValueError("bench_encoders needs at least one encoder")
    folder = resolve_dataset(dataset_folder)
    train, validation, test = _load_splits(folder, max_scans, seed)
    used: set[str] = set()
    labels = [_label(spec, used) for spec in encoders]
    resolved = [_resolve(spec, label) for spec, label in zip(encoders, labels, strict=True)]
    for encoder, label in zip(resolved, labels, strict=True):
        _check_fit(encoder, label, test, folder)
    rl_by_encoder, references, rl_source = _rl_lookup(rl_results)

    figure_rng = np.random.default_rng([seed, 0xF16])
    figure_scans = sorted(
        int(i) for i in figure_rng.choice(len(test), min(FIGURE_SCANS, len(test)), replace=False)
    )
    targets = {
        name: _probe_targets(split) for name, split in _named_splits(train, validation, test)
    }
    entries: list[dict[str, Any]] = []
    per_scan: dict[str, dict[str, FloatArray]] = {}
    kept: dict[str, dict[int, tuple[BoolArray, BoolArray]]] = {}
    for encoder, label in zip(resolved, labels, strict=True):
        result = reconstruction_metrics(
            encoder,
            test,
            image_config=image_config,
            batch_size=batch_size,
            seed=seed,
            keep=figure_scans,
            progress=progress,
            label=label,
        )
        latents = {
            "train": encode_dataset(
                encoder, train, batch_size=batch_size, progress=progress, label=label
            ),
            "test": result.latents,
        }
        if validation is not None:
            latents["validation"] = encode_dataset(
                encoder, validation, batch_size=batch_size, progress=progress, label=label
            )
        probes = {}
        for target in PROBE_TARGETS:
            if not _has_target(targets["train"][target]) or not _has_target(
                targets["test"][target]
            ):  # e.g. no pole in recorded real scans
                probes[target] = NO_PROBE
                continue
            probes[target] = linear_probe(
                latents["train"],
                targets["train"][target],
                latents["test"],
                targets["test"][target],
                validation=(
                    (latents["validation"], targets["validation"][target])
                    if validation is not None
                    else None
                ),
            )
        rl = rl_by_encoder.get(label)
        rl_entry = None
        if rl is not None:
            rl_entry = {
                "setup": rl["setup"],
                "seeds": rl["seeds"],
                "success": rl["success"],
                "relative": _relative_success(rl["success"], references),
            }
        if result.errors is not None:
            per_scan[label] = result.errors
            kept[label] = result.kept
        entries.append(
            {
                "name": label,
                "input_kind": encoder.input_kind,
                "latent_dim": int(encoder.latent_dim),
                "num_beams": getattr(encoder, "num_beams", None),
                "image_size": result.image_config.size,
                "image_extent_m": result.image_config.extent,
                "reconstruction": result.method,
                **{
                    metric: (_summary(result.errors[metric]) if result.errors is not None else None)
                    for metric in RECONSTRUCTION_METRICS
                },
                "probe_target": _probe_dict(probes["target"]),
                "probe_obstacle": _probe_dict(probes["obstacle"]),
                "rl": rl_entry,
                "_image_config": result.image_config,
            }
        )
    welch = []
    with_errors = [label for label in labels if label in per_scan]
    for metric in RECONSTRUCTION_METRICS:
        for i, first in enumerate(with_errors):
            for second in with_errors[i + 1 :]:
                test_result = welch_t_test(per_scan[first][metric], per_scan[second][metric])
                welch.append(
                    {
                        "metric": metric,
                        "a": first,
                        "b": second,
                        "mean_a": test_result.mean_a,
                        "mean_b": test_result.mean_b,
                        "t": test_result.t,
                        "df": test_result.df,
                        "p": test_result.p,
                    }
                )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    manifest_collection = test.collection
    results: dict[str, Any] = {
        "dataset": {
            "folder": str(folder),
            "env_id": manifest_collection.get("env_id"),
            "num_beams": test.lidar_config().num_beams,
            "scans": {
                "train": len(train),
                "validation": 0 if validation is None else len(validation),
                "test": len(test),
            },
            "max_scans": max_scans,
            "seed": seed,
        },
        "encoders": entries,
        "welch": welch,
        "rl": {"source": rl_source, "references": references},
        "metric_definitions": METRIC_DEFINITIONS,
        "per_scan": {
            label: {metric: values.tolist() for metric, values in errors.items()}
            for label, errors in per_scan.items()
        },
        "figure_scans": figure_scans,
        "command": command,
    }
    configs = {entry["name"]: entry["_image_config"] for entry in entries}
    for entry in entries:
        del entry["_image_config"]
    figures = _write_figures(
        out, test, kept, per_scan, figure_scans, with_errors, configs, image_config
    )
    results["files"] = {
        "markdown": str(out / "results.md"),
        "csv": str(out / "results.csv"),
        "json": str(out / "results.json"),
        **figures,
    }
    results = _jsonable(results)
    write_text(out / "results.md", results_markdown(results))
    write_text(out / "results.csv", _results_csv(results))
    write_json(out / "results.json", results)
    return results


def _named_splits(train, validation, test) -> Iterator[tuple[str, ScanDataset]]:
    yield "train", train
    if validation is not None:
        yield "validation", validation
    yield "test", test


def _probe_dict(probe: ProbeResult) -> dict[str, Any]:
    return {
        "r2": probe.r2,
        "r2_per_output": list(probe.r2_per_output),
        "rmse_m": probe.rmse,
        "lambda": probe.ridge_lambda,
        "lambda_source": probe.lambda_source,
        "n_train": probe.n_train,
        "n_test": probe.n_test,
    }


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
    "welch": (
        "Welch's unequal-variance t-test between two encoders' per-scan values: t, "
        "Welch-Satterthwaite df, two-sided p"
    ),
    "probe": (
        "ridge regression from standardised posterior means, fit on train, lambda from "
        f"{list(RIDGE_LAMBDAS)} by validation MSE (fixed {FALLBACK_LAMBDA} without a validation "
        "split), scored on test"
    ),
    "probe_target": (
        "the target pole's centre in the robot frame (x, y metres); R^2 variance-weighted over "
        "x and y; RMSE = root-mean-square Euclidean position error (m)"
    ),
    "probe_obstacle": "distance to the nearest obstacle = smallest valid range of the scan (m)",
    "rl_success": (
        "mean over seeds of the last evaluation's success_rate of the experiment setup whose "
        "agent used this encoder"
    ),
    "rl_relative": "(success - pole_blind) / (scripted_oracle - pole_blind)",
}
"""The definitions written into ``results.json`` and ``results.md``."""


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return None if math.isnan(number) else number
    if isinstance(value, Path):
        return str(value)
    return value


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


def results_markdown(results: Mapping[str, Any]) -> str:
    """The Markdown report of :func:`bench_encoders`' results: the table, then Welch's tests."""
    dataset = results["dataset"]
    scans = dataset["scans"]
    lines = [
        f"# Encoder benchmark on {dataset['folder']}",
        "",
        f"{dataset.get('env_id')}, {dataset['num_beams']} beams; scans: train {scans['train']}, "
        f"validation {scans['validation']}, test {scans['test']}"
        + (f" (at most {dataset['max_scans']} per split)" if dataset.get("max_scans") else "")
        + f"; seed {dataset['seed']}.",
        *([f"Command: `{results['command']}`."] if results.get("command") else []),
        "",
        "| encoder | input | k | FP (mean ± std) | FN | MSE (sum over pixels) | "
        "probe pole R² | probe pole RMSE (m) | probe nearest-obstacle R² | "
        "probe nearest-obstacle RMSE (m) | RL success | RL (s − blind)/(oracle − blind) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for entry in results["encoders"]:
        rl = entry.get("rl") or {}
        lines.append(
            f"| {entry['name']} | {_input(entry, dataset['num_beams'])} | {entry['latent_dim']} | "
            f"{_mean_std(entry['fp'])} | {_mean_std(entry['fn'])} | {_mean_std(entry['mse'])} | "
            f"{_number(entry['probe_target']['r2'])} | "
            f"{_number(entry['probe_target']['rmse_m'])} | "
            f"{_number(entry['probe_obstacle']['r2'])} | "
            f"{_number(entry['probe_obstacle']['rmse_m'])} | "
            f"{_number(rl.get('success'), '.2f')} | {_number(rl.get('relative'), '.2f')} |"
        )
    definitions = results.get("metric_definitions", METRIC_DEFINITIONS)
    lines += [
        "",
        f"FP, FN, MSE on the test split, decoded from {definitions['latent']}. "
        f"FP: {definitions['fp']}; FN: {definitions['fn']}; both from a sample of the "
        f"generative model ({definitions['sample']}). MSE: {definitions['mse']}, of the "
        f"expectation ({definitions['expectation']}). ± is the {definitions['std']}. "
        "– : not available (an encoder without a decoder or `reconstruct`, or no RL result).",
        "",
        f"Probes: {definitions['probe']}. Pole: {definitions['probe_target']}. "
        f"Nearest obstacle: {definitions['probe_obstacle']}.",
    ]
    sizes = {(e["image_size"], e["image_extent_m"]) for e in results["encoders"] if e["fp"]}
    if len(sizes) > 1:
        lines += [
            "",
            "Note: the encoders' reconstructions use different image geometries "
            f"{sorted(sizes)}; pixel counts are comparable only within one geometry.",
        ]
    rl = results.get("rl") or {}
    if rl.get("source"):
        references = rl.get("references") or {}
        lines += [
            "",
            f"RL: {definitions['rl_success']} ({rl['source']}); relative: "
            f"{definitions['rl_relative']}"
            + (
                "; references: "
                + ", ".join(
                    f"{name} {_number(ref.get('success_rate'), '.2f')}"
                    for name, ref in references.items()
                    if isinstance(ref, Mapping)
                )
                if references
                else "; no reference agents recorded"
            )
            + ".",
        ]
    lines += ["", "## Welch's t-test (unequal variances, two-sided)", ""]
    if results["welch"]:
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
    else:
        lines.append("No pair of encoders with reconstructions to compare.")
    return "\n".join(lines) + "\n"


CSV_COLUMNS = (
    "encoder",
    "input_kind",
    "latent_dim",
    "image_size",
    "test_scans",
    "reconstruction",
    "fp_mean",
    "fp_std",
    "fn_mean",
    "fn_std",
    "mse_mean",
    "mse_std",
    "probe_target_r2",
    "probe_target_rmse_m",
    "probe_target_lambda",
    "probe_obstacle_r2",
    "probe_obstacle_rmse_m",
    "probe_obstacle_lambda",
    "rl_setup",
    "rl_seeds",
    "rl_success",
    "rl_relative",
)
"""Columns of ``results.csv`` (one row per encoder; empty cells where not available)."""


def _results_csv(results: Mapping[str, Any]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for entry in results["encoders"]:
        rl = entry.get("rl") or {}
        row: dict[str, Any] = {
            "encoder": entry["name"],
            "input_kind": entry["input_kind"],
            "latent_dim": entry["latent_dim"],
            "image_size": entry["image_size"],
            "test_scans": results["dataset"]["scans"]["test"],
            "reconstruction": entry["reconstruction"],
            "probe_target_r2": entry["probe_target"]["r2"],
            "probe_target_rmse_m": entry["probe_target"]["rmse_m"],
            "probe_target_lambda": entry["probe_target"]["lambda"],
            "probe_obstacle_r2": entry["probe_obstacle"]["r2"],
            "probe_obstacle_rmse_m": entry["probe_obstacle"]["rmse_m"],
            "probe_obstacle_lambda": entry["probe_obstacle"]["lambda"],
            "rl_setup": rl.get("setup"),
            "rl_seeds": rl.get("seeds"),
            "rl_success": rl.get("success"),
            "rl_relative": rl.get("relative"),
        }
        for metric in RECONSTRUCTION_METRICS:
            summary = entry[metric] or {}
            row[f"{metric}_mean"] = summary.get("mean")
            row[f"{metric}_std"] = summary.get("std")
        writer.writerow({key: "" if value is None else value for key, value in row.items()})
    return buffer.getvalue()


# -- figures ----------------------------------------------------------------------------------

_TP = (0.0, 0.0, 0.0)
_FP = (0.85, 0.1, 0.1)
_FN = (0.1, 0.3, 0.9)


def _overlay(truth: BoolArray, sample: BoolArray | None) -> np.ndarray:
    rgb = np.ones((*truth.shape, 3), dtype=np.float32)
    if sample is None:
        rgb[truth] = _TP
        return rgb
    rgb[sample & truth] = _TP
    rgb[sample & ~truth] = _FP
    rgb[~sample & truth] = _FN
    return rgb


def _crop(images: Sequence[BoolArray], margin: int = 8) -> tuple[slice, slice]:
    """Rows and columns holding every occupied pixel of ``images`` and the centre (the robot)."""
    size_r, size_c = images[0].shape
    rows = [size_r // 2 - 1, size_r // 2]
    cols = [size_c // 2 - 1, size_c // 2]
    for image in images:
        r, c = np.nonzero(image)
        if len(r):
            rows += [int(r.min()), int(r.max())]
            cols += [int(c.min()), int(c.max())]
    return (
        slice(max(0, min(rows) - margin), min(size_r, max(rows) + margin + 1)),
        slice(max(0, min(cols) - margin), min(size_c, max(cols) + margin + 1)),
    )


def _save_figure(figure, path: Path) -> None:
    write_figure(path, figure)


def _write_figures(
    out: Path,
    test: ScanDataset,
    kept: Mapping[str, Mapping[int, tuple[BoolArray, BoolArray]]],
    per_scan: Mapping[str, Mapping[str, FloatArray]],
    figure_scans: Sequence[int],
    labels: Sequence[str],
    configs: Mapping[str, OccupancyImageConfig],
    default_config: OccupancyImageConfig,
) -> dict[str, str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch
    except ImportError:
        return {"figures_skipped": "matplotlib not installed: pip install 'lidar-nav-envs[plot]'"}

    files = {}
    # reconstructions.png: per scan (row) the true image, then each encoder's sample.
    columns = 1 + len(labels)
    rows = max(1, len(figure_scans))
    figure, axes = plt.subplots(
        rows, columns, figsize=(max(2.8 * columns, 8.0), 3.1 * rows + 0.6), dpi=110, squeeze=False
    )
    lidar = test.lidar_config()
    for row, index in enumerate(figure_scans):
        truth_config = configs[labels[0]] if labels else default_config
        panels: list[tuple[str, BoolArray, BoolArray | None, str, OccupancyImageConfig]] = [
            (
                f"true image (scan {index})",
                occupancy_images(test.ranges[index], lidar, truth_config),
                None,
                "",
                truth_config,
            )
        ]
        for label in labels:
            truth, sample = kept[label][index]
            fp = int(per_scan[label]["fp"][index])
            fn = int(per_scan[label]["fn"][index])
            panels.append((label, truth, sample, f"FP {fp}, FN {fn}", configs[label]))
        same_geometry = len({panel[1].shape for panel in panels}) == 1
        row_crop = _crop([image for panel in panels for image in panel[1:3] if image is not None])
        for column, axis in enumerate(axes[row]):
            axis.set_xticks([])
            axis.set_yticks([])
            title, truth, sample, note, config = panels[column]
            # One window per row (the union of all panels) unless the geometries differ.
            crop_r, crop_c = (
                row_crop
                if same_geometry
                else _crop([truth] + ([sample] if sample is not None else []))
            )
            axis.imshow(_overlay(truth, sample)[crop_r, crop_c], interpolation="nearest")
            # The robot centre is the corner between pixels size/2 - 1 and size/2.
            centre = config.size / 2 - 0.5
            axis.plot(
                centre - crop_c.start,
                centre - crop_r.start,
                "o",
                markersize=9,
                markerfacecolor="none",
                markeredgecolor="tab:orange",
                markeredgewidth=1.8,
            )
            x, y = (float(v) for v in test.target_relative[index])
            pole_row = centre - x / config.resolution - crop_r.start
            pole_col = centre - y / config.resolution - crop_c.start
            height, width = crop_r.stop - crop_r.start, crop_c.stop - crop_c.start
            if 0 <= pole_row < height and 0 <= pole_col < width:
                axis.plot(
                    pole_col,
                    pole_row,
                    "o",
                    markersize=9,
                    markerfacecolor="none",
                    markeredgecolor="gold",
                    markeredgewidth=1.8,
                )
            axis.set_title(f"{title}\n{note}" if note else title, fontsize=7)
    handles = [
        Patch(color=_TP, label="occupied in both (true positive)"),
        Patch(color=_FP, label="false positive"),
        Patch(color=_FN, label="false negative"),
        Line2D(
            [],
            [],
            marker="o",
            linestyle="",
            markerfacecolor="none",
            markeredgecolor="tab:orange",
            label="robot",
        ),
        Line2D(
            [],
            [],
            marker="o",
            linestyle="",
            markerfacecolor="none",
            markeredgecolor="gold",
            label="target pole",
        ),
    ]
    figure.legend(handles=handles, loc="lower center", ncol=5, fontsize=7, frameon=False)
    figure.suptitle(
        "Reconstruction samples (decoded from the posterior mean), cropped to the occupied area",
        fontsize=9,
    )
    figure.tight_layout(rect=(0, 0.05, 1, 0.97))
    _save_figure(figure, out / "reconstructions.png")
    files["reconstructions"] = str(out / "reconstructions.png")

    # errors.png: the distribution of per-scan FP, FN, MSE per encoder.
    figure, axes = plt.subplots(1, 3, figsize=(4.0 * 3, 3.6), dpi=110, squeeze=False)
    names = {"fp": "FP (pixels)", "fn": "FN (pixels)", "mse": "MSE (sum over pixels)"}
    for axis, metric in zip(axes[0], RECONSTRUCTION_METRICS, strict=True):
        axis.set_title(names[metric], fontsize=9)
        if not labels:
            axis.text(0.5, 0.5, "no encoder with a decoder", ha="center", va="center")
            axis.set_xticks([])
            continue
        axis.boxplot([per_scan[label][metric] for label in labels])
        axis.set_xticks(range(1, len(labels) + 1), labels, rotation=20, ha="right", fontsize=7)
        axis.grid(alpha=0.3, axis="y")
    figure.suptitle(f"Per-scan reconstruction errors on the test split ({len(test)} scans)")
    figure.tight_layout()
    _save_figure(figure, out / "errors.png")
    files["errors"] = str(out / "errors.png")
    return files
