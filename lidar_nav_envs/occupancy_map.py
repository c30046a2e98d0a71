"""Occupancy grid maps built from recorded scans and their poses (for the replay env).

A cell is *free* when some beam passed through it and *occupied* when a beam ended in it
(occupied wins). Every cell that is not free, occupied or never observed alike, is *blocked*:
the robot may only move through space that a recording has seen empty. The clearance map holds,
for every cell centre, the distance (metres) to the nearest blocked cell centre.

Frames: the world frame of the recording's poses; cell ``(i, j)`` covers
``[x0 + i * res, x0 + (i + 1) * res) x [y0 + j * res, ...)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidar_nav_envs._optional import compiled_kernels
from lidar_nav_envs.geometry import FloatArray


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A 2D grid map.

    Attributes:
        origin: world ``(x, y)`` of the corner of cell ``(0, 0)`` (metres).
        resolution: cell side (metres).
        occupied, free: bool ``(nx, ny)``.
        clearance: float32 ``(nx, ny)``: distance from each cell centre to the nearest blocked
            cell centre (0 in blocked cells), metres.
    """

    origin: tuple[float, float]
    resolution: float
    occupied: np.ndarray
    free: np.ndarray
    clearance: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        x0, y0 = self.origin
        nx, ny = self.shape
        return x0, y0, x0 + nx * self.resolution, y0 + ny * self.resolution

    def cells(self, points: FloatArray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cell indices of world points ``(..., 2)`` and whether they lie inside the map."""
        i = np.floor((points[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        j = np.floor((points[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (i >= 0) & (i < self.shape[0]) & (j >= 0) & (j < self.shape[1])
        return np.clip(i, 0, self.shape[0] - 1), np.clip(j, 0, self.shape[1] - 1), inside

    def clearance_at(self, points: FloatArray) -> np.ndarray:
        """Clearance (metres) of the cells holding ``points``; 0 outside the map."""
        i, j, inside = self.cells(np.asarray(points, dtype=np.float64))
        return np.where(inside, self.clearance[i, j], 0.0)


def _mark_beams_numpy(xs, ys, ends_x, ends_y, hit, origin, resolution, free, occupied) -> None:
    """The numpy form of the compiled ``mark_beams`` (same sampling every half cell)."""
    step = resolution / 2.0
    for k in range(ends_x.shape[0]):
        dx, dy = ends_x[k] - xs[k], ends_y[k] - ys[k]
        length = np.hypot(dx, dy)
        usable = length > 0  # False for NaN (no return)
        counts = np.where(usable, (np.where(usable, length, 0.0) / step).astype(np.int64), 0)
        beam = np.repeat(np.arange(len(dx)), counts)
        s = np.concatenate([np.arange(c) for c in counts]) if counts.sum() else np.zeros(0)
        t = s * step / length[beam]
        i = np.floor((xs[k] + dx[beam] * t - origin[0]) / resolution).astype(np.int64)
        j = np.floor((ys[k] + dy[beam] * t - origin[1]) / resolution).astype(np.int64)
        inside = (i >= 0) & (i < free.shape[0]) & (j >= 0) & (j < free.shape[1])
        free[i[inside], j[inside]] = True
        ends = hit[k] & usable
        i = np.floor((ends_x[k, ends] - origin[0]) / resolution).astype(np.int64)
        j = np.floor((ends_y[k, ends] - origin[1]) / resolution).astype(np.int64)
        occupied[i, j] = True


def build_map(
    ranges: np.ndarray,
    angles: np.ndarray,
    poses: np.ndarray,
    *,
    resolution: float = 0.1,
    max_range: float = 10.0,
    margin: float = 2.0,
) -> OccupancyMap:
    """Build a map from scans ``(N, B)`` (metres, 0 = no return), beam angles ``(B,)`` and the
    sensor poses ``(N, 3)`` they were taken from.

    A beam marks the cells it passes as free up to ``max_range`` and, if it returned within
    ``max_range``, its end cell as occupied (far returns are sparse and add little near the
    recorded path); ``margin`` metres of blocked cells pad the map. Compiled with numba where
    installed; the numpy form samples the beams identically.
    """
    try:
        from scipy.ndimage import distance_transform_edt
    except ImportError as error:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            "building a map needs scipy: pip install 'lidar-nav-envs[real]'"
        ) from error
    ranges = np.asarray(ranges, dtype=np.float64)
    poses = np.asarray(poses, dtype=np.float64)
    returned = ranges > 0
    hit = returned & (ranges <= max_range)
    # Beams beyond max_range still show free space up to it; no-return beams show nothing.
    marched = np.where(returned, np.minimum(ranges, max_range), np.nan)
    world_angles = poses[:, 2:3] + angles[None, :]
    ends_x = poses[:, 0:1] + marched * np.cos(world_angles)
    ends_y = poses[:, 1:2] + marched * np.sin(world_angles)
    points_x = np.concatenate([poses[:, 0], ends_x[returned]])
    points_y = np.concatenate([poses[:, 1], ends_y[returned]])
    origin = (float(points_x.min() - margin), float(points_y.min() - margin))
    shape = (
        int(np.ceil((points_x.max() + margin - origin[0]) / resolution)),
        int(np.ceil((points_y.max() + margin - origin[1]) / resolution)),
    )
    free = np.zeros(shape, dtype=bool)
    occupied = np.zeros(shape, dtype=bool)
    kernels = compiled_kernels()
    mark = kernels.mark_beams if kernels is not None else None
    if mark is not None:
        mark(
            poses[:, 0],
            poses[:, 1],
            ends_x,
            ends_y,
            hit,
            origin[0],
            origin[1],
            resolution,
            free,
            occupied,
        )
    else:
        _mark_beams_numpy(
            poses[:, 0], poses[:, 1], ends_x, ends_y, hit, origin, resolution, free, occupied
        )
    free &= ~occupied
    clearance = (distance_transform_edt(free) * resolution).astype(np.float32)
    for array in (free, occupied, clearance):
        array.setflags(write=False)
    return OccupancyMap(
        origin=origin, resolution=resolution, occupied=occupied, free=free, clearance=clearance
    )
