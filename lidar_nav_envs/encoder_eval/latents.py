"""Encoding a split: scans -> the encoder's inputs -> posterior means, in batches.

The benchmark feeds an encoder exactly what the observation wrappers feed it
(:class:`~lidar_nav_envs.wrappers.latent.LatentPipeline`: ranges, or occupancy images in the
encoder's own geometry), so a latent here is the latent an agent sees.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from lidar_nav_envs.datasets import ScanDataset
from lidar_nav_envs.encoders import encode_checked
from lidar_nav_envs.progress import track
from lidar_nav_envs.sensor import LidarConfig

DEFAULT_BATCH_SIZE = 64
"""Scans per encoder/decoder call. The image VAE's decoder holds about 17 MB of activations per
320 x 320 image, about 1.1 GB for a batch of 64."""


def batches(n: int, batch_size: int) -> list[slice]:
    """``n`` items cut into consecutive slices of at most ``batch_size``."""
    return [slice(start, min(start + batch_size, n)) for start in range(0, n, batch_size)]


def latent_pipeline(encoder: Any, lidar: LidarConfig):
    """The wrappers' scan-to-input pipeline for ``encoder`` (resolved) on ``lidar``'s scans."""
    from lidar_nav_envs.wrappers.latent import LatentPipeline

    return LatentPipeline(encoder, lidar)


def tracked_batches(
    dataset: ScanDataset, batch_size: int, *, progress: bool, description: str
) -> Iterable[slice]:
    """The batches of a split, behind a progress bar when ``progress``."""
    return track(
        batches(len(dataset), batch_size),
        enabled=progress,
        description=f"{description} ({dataset.split})",
        unit="batch",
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
    pipeline = latent_pipeline(encoder, dataset.lidar_config())
    label = label or type(pipeline.encoder).__name__
    parts = tracked_batches(dataset, batch_size, progress=progress, description=f"encode {label}")
    return _posterior_means(pipeline, dataset.ranges, parts)


def encode_ranges(
    encoder: Any, ranges: np.ndarray, lidar: LidarConfig, *, batch_size: int = DEFAULT_BATCH_SIZE
) -> np.ndarray:
    """The posterior means of scans ``(N, num_beams)`` (metres) made by ``lidar``, float32
    ``(N, latent_dim)``, in batches of ``batch_size``."""
    pipeline = latent_pipeline(encoder, lidar)
    return _posterior_means(pipeline, ranges, batches(len(ranges), batch_size))


def _posterior_means(pipeline: Any, ranges: np.ndarray, parts: Iterable[slice]) -> np.ndarray:
    means = [encode_checked(pipeline.encoder, pipeline.inputs(ranges[part]))[0] for part in parts]
    k = int(pipeline.encoder.latent_dim)
    return np.concatenate(means) if means else np.zeros((0, k), np.float32)


ACTIVITY_THRESHOLD = 0.01
"""A latent dimension is *active* when its posterior mean varies across scans with a variance
above this (Burda et al. 2016's criterion for a VAE with a N(0, 1) prior): below it, the
dimension says about the same for every scan, i.e. its posterior collapsed onto the prior."""


def latent_activity(latents: np.ndarray, threshold: float = ACTIVITY_THRESHOLD) -> dict[str, Any]:
    """How many of the latent's dimensions are in use, from posterior means ``(N, k)``.

    Returns ``{"active": count, "latent_dim": k, "threshold": threshold, "variances": per
    dimension}``: the variance across scans (ddof 0) of each dimension's posterior mean; the
    count and the variances are ``None`` with fewer than two scans.
    """
    latents = np.asarray(latents, dtype=np.float64)
    if latents.ndim != 2:
        raise ValueError(f"latents must be (N, k) posterior means, got shape {latents.shape}")
    k = latents.shape[1]
    if len(latents) < 2:
        return {"active": None, "latent_dim": k, "threshold": threshold, "variances": [None] * k}
    variances = latents.var(axis=0)
    return {
        "active": int((variances > threshold).sum()),
        "latent_dim": k,
        "threshold": threshold,
        "variances": [float(v) for v in variances],
    }


__all__ = [
    "ACTIVITY_THRESHOLD",
    "DEFAULT_BATCH_SIZE",
    "batches",
    "encode_dataset",
    "encode_ranges",
    "latent_activity",
    "latent_pipeline",
    "tracked_batches",
]
