"""Reconstruction metrics: FP, FN and MSE of decoded occupancy images against the true ones.

The paper's section "Reconstruction Error" and its table of FP, FN, MSE. Per test scan, the TRUE
local image is ``occupancy_images(true ranges)`` (bool, ``H x W``; the paper's 320 x 320 pixels
over 20 m x 20 m, True = occupied). The latent that is decoded is the posterior MEAN
``z = mean(q(z|x))`` (not a sample of the posterior), so the metrics measure the decoder's
generative model at the encoder's best guess. Two reconstructions are made from it:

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

How an encoder is decoded is found by :func:`find_reconstructor`, which asks each of
:data:`RECONSTRUCTOR_FINDERS` in turn: the bundled :class:`~lidar_nav_envs.models.ImageVAE` and
:class:`~lidar_nav_envs.models.RangeVAE` (directly or in a
:class:`~lidar_nav_envs.models.TorchEncoder`) through their decoders; any other encoder through
an optional method ``reconstruct(inputs, rng) -> (sample_images, expected_images)``: ``inputs``
is the batch ``encode`` gets, ``rng`` a seeded :class:`numpy.random.Generator`,
``sample_images`` bool ``(N, H, W)`` and ``expected_images`` float ``(N, H, W)`` in the true
image's geometry (the encoder's ``image_config`` if it has one, else the benchmark's, 320 x 320
by default); it should decode its posterior mean as well. Encoders with neither get empty
reconstruction columns.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lidar_nav_envs import seeds
from lidar_nav_envs._validation import check_integer
from lidar_nav_envs.datasets import ScanDataset
from lidar_nav_envs.encoder_eval.errors import EncoderError
from lidar_nav_envs.encoder_eval.latents import (
    DEFAULT_BATCH_SIZE,
    latent_pipeline,
    tracked_batches,
)
from lidar_nav_envs.encoder_eval.pole import PoleReconstruction, PoleReconstructionAccumulator
from lidar_nav_envs.encoders import Encoder, _is_torch_module, encode_checked
from lidar_nav_envs.preprocessing import (
    DEFAULT_IMAGE_CONFIG,
    OccupancyImageConfig,
    occupancy_images,
)
from lidar_nav_envs.sensor import LidarConfig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

RECONSTRUCTION_METRICS = ("fp", "fn", "mse")
"""Per-scan reconstruction metrics (see the module docstring for their exact definitions)."""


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
    true = as_binary(true, "truth")
    drawn = as_binary(drawn, "sample")
    if not np.all(np.isfinite(expectation)):
        raise ValueError("expected images must be finite")
    fp = np.count_nonzero(drawn & ~true, axis=(1, 2)).astype(np.float64)
    fn = np.count_nonzero(~drawn & true, axis=(1, 2)).astype(np.float64)
    squared = np.square(expectation - true.astype(np.float32))
    mse = squared.sum(axis=(1, 2), dtype=np.float64)
    return {"fp": fp, "fn": fn, "mse": mse}


def as_binary(images: np.ndarray, label: str) -> BoolArray:
    """``images`` as bool; ``ValueError`` naming ``label`` unless every value is 0 or 1."""
    if images.dtype == np.bool_:
        return images
    if not np.all((images == 0) | (images == 1)):
        raise ValueError(f"{label} images must be binary (bool or 0/1)")
    return images.astype(np.bool_)


# -- how an encoder is decoded ------------------------------------------------------------------

Reconstructor = Callable[
    [np.ndarray, np.ndarray, np.random.Generator], tuple[np.ndarray, np.ndarray]
]
"""``(inputs, latent_mean, rng) -> (sample bool (N, H, W), expected float (N, H, W))``, and a
range decoder's mean ranges ``(N, num_beams)`` in metres as a third element where it has them
(the pole metrics' range errors)."""


@dataclass(frozen=True)
class ReconstructionRequest:
    """What a reconstructor finder is told about the encoder it is asked to decode.

    Attributes:
        encoder: the resolved encoder.
        lidar: the dataset's lidar (range reconstructions are drawn into images with it).
        image_config: the geometry of the true images.
        seed: seeds the torch generator of Gaussian range samples.
        label: the encoder's name in error messages.
    """

    encoder: Encoder
    lidar: LidarConfig
    image_config: OccupancyImageConfig
    seed: int
    label: str


ReconstructorFinder = Callable[[ReconstructionRequest], "tuple[Reconstructor, str] | None"]
"""``finder(request) -> (reconstructor, description)``, or ``None`` when it cannot decode it."""


def vae_reconstructor(request: ReconstructionRequest) -> tuple[Reconstructor, str] | None:
    """The decoder-based reconstruction of a bundled VAE architecture, if the encoder is one."""
    encoder = request.encoder
    module = getattr(encoder, "module", encoder)
    if not _is_torch_module(module):
        return None
    import torch

    from lidar_nav_envs.models.image_vae import ImageVAE
    from lidar_nav_envs.models.range_vae import RangeVAE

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

    generator = torch.Generator(device="cpu").manual_seed(int(request.seed))
    lidar, image_config = request.lidar, request.image_config

    def range_vae(inputs, mean, rng):
        with torch.inference_mode():
            z = latent(mean)
            drawn = module.reconstruct_ranges(z, sample=True, generator=generator)
            mean_ranges = module.reconstruct_ranges(z, sample=False)
        mean_ranges = mean_ranges.float().cpu().numpy()
        sample = occupancy_images(drawn.float().cpu().numpy(), lidar, image_config)
        expected = occupancy_images(mean_ranges, lidar, image_config)
        return sample, expected.astype(np.float32), mean_ranges

    return range_vae, "range VAE decoder: Gaussian range sample / mean ranges, drawn as images"


def _find_reconstruct(encoder: Encoder) -> Callable[..., Any] | None:
    for owner in (encoder, getattr(encoder, "module", None)):
        method = getattr(owner, "reconstruct", None) if owner is not None else None
        if callable(method):
            return method
    return None


def user_reconstructor(request: ReconstructionRequest) -> tuple[Reconstructor, str] | None:
    """The encoder's own ``reconstruct(inputs, rng)`` (or its module's), if it has one."""
    method = _find_reconstruct(request.encoder)
    if method is None:
        return None
    label = request.label

    def user(inputs, mean, rng):
        result = method(inputs, rng)
        if not (isinstance(result, tuple) and len(result) == 2):
            raise EncoderError(
                f"encoder {label!r}: reconstruct(inputs, rng) must return a tuple "
                "(sample_images, expected_images)"
            )
        return np.asarray(result[0]), np.asarray(result[1], dtype=np.float32)

    return user, "encoder.reconstruct(inputs, rng)"


RECONSTRUCTOR_FINDERS: tuple[ReconstructorFinder, ...] = (vae_reconstructor, user_reconstructor)
"""Asked in order by :func:`find_reconstructor`; the first that answers decodes the encoder."""


def find_reconstructor(request: ReconstructionRequest) -> tuple[Reconstructor, str] | None:
    """``(reconstructor, description)`` of the first finder that can decode the encoder."""
    for finder in RECONSTRUCTOR_FINDERS:
        found = finder(request)
        if found is not None:
            return found
    return None


# -- the metrics of one split -------------------------------------------------------------------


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
        pole: the pole figures where asked for and the encoder has a decoder, else ``None``.
    """

    latents: np.ndarray
    errors: dict[str, FloatArray] | None
    method: str | None
    image_config: OccupancyImageConfig
    kept: dict[int, tuple[BoolArray, BoolArray]]
    pole: PoleReconstruction | None = None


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
    pole_radius: float | None = None,
    pole_controls: np.ndarray | None = None,
) -> ReconstructionResult:
    """Posterior means and per-scan FP, FN, MSE of one encoder on one split.

    Args:
        encoder: anything :func:`~lidar_nav_envs.encoders.resolve_encoder` takes.
        dataset: the split (its ``lidar`` draws the images).
        image_config: the true images' geometry for range encoders without an
            ``image_config`` (image encoders use their own, as the wrappers do).
        batch_size: scans per encoder and decoder call.
        seed: seeds the numpy generator (Bernoulli pixel samples, ``reconstruct``'s ``rng``;
            stream :data:`~lidar_nav_envs.seeds.BENCHMARK_SAMPLES`) and the torch generator
            (Gaussian range samples); the same seed gives the same result.
        keep: scan indices whose true and sampled images are returned (for figures).
        progress: show a tqdm bar over the batches.
        label: the encoder's name in error messages.
        pole_radius, pole_controls: where given (metres; ``(N, 2)`` control positions, another
            scan's pole), the reconstructions also give the pole figures
            (:mod:`~lidar_nav_envs.encoder_eval.pole`) against the split's ``target_relative``,
            in the true images' geometry.

    Returns:
        A :class:`ReconstructionResult` (``errors`` is ``None`` for an encoder without a
        decoder or ``reconstruct``).
    """
    check_integer("reconstruction_metrics", "batch_size", batch_size, low=1)
    lidar = dataset.lidar_config()
    pipeline = latent_pipeline(encoder, lidar)
    resolved = pipeline.encoder
    label = label or type(resolved).__name__
    truth_config = _truth_config(resolved, pipeline, image_config)
    rng = seeds.stream(seed, seeds.BENCHMARK_SAMPLES)
    found = find_reconstructor(
        ReconstructionRequest(resolved, lidar, truth_config, int(seed), label)
    )
    reconstruct, method = found if found is not None else (None, None)
    pole = None
    if pole_radius is not None and pole_controls is not None and reconstruct is not None:
        pole = PoleReconstructionAccumulator(lidar, truth_config, radius=pole_radius)
    keep_set = set(int(i) for i in keep)
    latents, kept = [], {}
    errors: dict[str, list[FloatArray]] = {name: [] for name in RECONSTRUCTION_METRICS}
    for part in tracked_batches(
        dataset, batch_size, progress=progress, description=f"reconstruct {label}"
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
        sample, expected, *more = reconstruct(inputs, mean, rng)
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
        if pole is not None:
            pole.add(
                scans,
                dataset.target_relative[part],
                pole_controls[part],
                expected,
                sample,
                reconstructed_ranges=more[0] if more else None,
            )
        for index in range(part.start, part.stop):
            if index in keep_set:
                kept[index] = (
                    np.array(truth[index - part.start], dtype=np.bool_),
                    as_binary(np.asarray(sample[index - part.start]), "sample").copy(),
                )
    k = int(resolved.latent_dim)
    return ReconstructionResult(
        latents=np.concatenate(latents) if latents else np.zeros((0, k), np.float32),
        errors=None if reconstruct is None else {n: np.concatenate(v) for n, v in errors.items()},
        method=method,
        image_config=truth_config,
        kept=kept,
        pole=None if pole is None else pole.result(),
    )


__all__ = [
    "RECONSTRUCTION_METRICS",
    "RECONSTRUCTOR_FINDERS",
    "ReconstructionRequest",
    "ReconstructionResult",
    "Reconstructor",
    "ReconstructorFinder",
    "as_binary",
    "find_reconstructor",
    "reconstruction_errors",
    "reconstruction_metrics",
    "user_reconstructor",
    "vae_reconstructor",
]
