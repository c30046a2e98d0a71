"""Lidar scans -> occupancy images with numpy alone: the input of an exported image policy.

``lidar-nav export-policy`` copies this file beside an ONNX policy that reads occupancy images
(as ``occupancy_image.py``), so that a robot draws the image without torch or lidar_nav_envs; the
JSON sidecar's ``"image"`` entry holds the parameters. It draws exactly what
:func:`lidar_nav_envs.preprocessing.occupancy_images` draws (tests compare them pixel by pixel).

The image: ``size x size`` pixels over ``extent x extent`` metres centred on the robot; the
robot's forward axis (+x) points up (row 0), its left (+y) to column 0. Every beam whose range
is finite, ``> 0`` and ``<= max_range`` marks the pixel of its end point
``mount + range * (cos a, sin a)`` (robot frame, metres) with 1.0; everything else is 0.0.

Usage on the robot::

    import json, occupancy_image
    draw = occupancy_image.drawer(json.load(open("policy.json"))["image"])
    images = draw(scans)  # (N, num_beams) metres -> (N, 1, size, size) float32
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np


def occupancy_images(
    scans: np.ndarray,
    *,
    beam_angles: Sequence[float],
    mount: Sequence[float] = (0.0, 0.0),
    size: int = 320,
    extent: float = 20.0,
    max_range: float = 10.0,
) -> np.ndarray:
    """Occupancy images ``(N, 1, size, size)`` float32 (1.0 = occupied) of ``scans``.

    Args:
        scans: ``(N, num_beams)`` ranges in metres (0.0, negative, NaN, inf: no return).
        beam_angles: each beam's angle in the robot frame (radians, x forward, y left).
        mount: the sensor's position ``(x, y)`` in the robot frame (metres).
        size: pixels per side; extent: metres per side; max_range: the longest range drawn.
    """
    scans = np.asarray(scans)
    angles = np.asarray(beam_angles, dtype=np.float64)
    if scans.ndim != 2 or scans.shape[1] != len(angles):
        raise ValueError(f"scans must have shape (N, {len(angles)}), got {scans.shape}")
    scale = -1.0 / (extent / size)  # pixels per metre, rows and columns grow backwards
    coef = np.stack([np.cos(angles), np.sin(angles)])[:, None, :] * scale
    offset = size / 2 + np.asarray(mount, dtype=np.float64).reshape(2, 1, 1) * scale
    valid = (scans > 0.0) & (scans <= max_range)  # False for NaN and +inf
    pixels = np.multiply(np.where(valid, scans, 0.0), coef, dtype=np.float64) + offset
    valid &= ((pixels >= 0.0) & (pixels < size)).all(axis=0)
    rows, cols = np.floor(pixels).astype(np.intp)
    scan_index = np.broadcast_to(np.arange(len(scans))[:, None], valid.shape)
    images = np.zeros((len(scans), 1, size, size), dtype=np.float32)
    images[scan_index[valid], 0, rows[valid], cols[valid]] = 1.0
    return images


def drawer(parameters: Mapping[str, Any]) -> Callable[[np.ndarray], np.ndarray]:
    """:func:`occupancy_images` with the parameters of a sidecar's ``"image"`` entry."""
    keys = ("beam_angles", "mount", "size", "extent", "max_range")
    chosen = {k: parameters[k] for k in keys}
    return lambda scans: occupancy_images(scans, **chosen)
