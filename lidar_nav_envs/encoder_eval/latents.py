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
    parts = [
        encode_checked(pipeline.encoder, pipeline.inputs(dataset.ranges[part]))[0]
        for part in tracked_batches(
            dataset, batch_size, progress=progress, description=f"encode {label}"
        )
    ]
    k = int(pipeline.encoder.latent_dim)
    return np.concatenate(parts) if parts else np.zeros((0, k), np.float32)


__all__ = ["DEFAULT_BATCH_SIZE", "batches", "encode_dataset", "latent_pipeline", "tracked_batches"]
