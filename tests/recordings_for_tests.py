"""Recordings made from others, for the reader and replay tests."""

from __future__ import annotations

import itertools
import math

import numpy as np


def flaser_line(ranges, stamp: float = 1.0, pose=(0.0, 0.0, 0.0)) -> str:
    """A CARMEN FLASER line: the ranges (``%g``), the corrected pose (``repr``, every digit)
    and zero odometry, the timestamp (``repr``), a host and the logger timestamp."""
    values = " ".join(f"{r:g}" for r in ranges)
    x, y, yaw = (repr(float(v)) for v in pose)
    return f"FLASER {len(ranges)} {values} {x} {y} {yaw} 0 0 0 {stamp!r} host {stamp!r}"


def flaser_log(ranges, poses=None, stamps=None) -> str:
    """A CARMEN log of FLASER lines, one per row of ``ranges`` (poses and stamps per row)."""
    poses = np.zeros((len(ranges), 3)) if poses is None else poses
    stamps = np.arange(len(ranges), dtype=float) if stamps is None else stamps
    lines = (
        flaser_line(row, float(t), pose) for row, t, pose in zip(ranges, stamps, poses, strict=True)
    )
    return "\n".join(lines) + "\n"


def drifting(poses: np.ndarray, degrees_per_metre: float) -> np.ndarray:
    """Poses as an odometry whose heading drifts by ``degrees_per_metre`` of travel would
    give them (each step's motion kept in the robot frame, the heading error accumulating)."""
    out = [poses[0].copy()]
    for before, after in itertools.pairwise(poses):
        c, s = math.cos(before[2]), math.sin(before[2])
        dx, dy = after[0] - before[0], after[1] - before[1]
        local = np.array([c * dx + s * dy, -s * dx + c * dy])
        turn = after[2] - before[2] + math.radians(degrees_per_metre) * float(np.hypot(*local))
        x, y, yaw = out[-1]
        c, s = math.cos(yaw), math.sin(yaw)
        out.append(
            np.array([x + c * local[0] - s * local[1], y + s * local[0] + c * local[1], yaw + turn])
        )
    return np.array(out)


def two_laps(step: float = 0.25):
    """A synthetic recording with corrected poses: two laps around a 8 x 4 m block in a 24 x 12 m
    room, the second 1.2 m inside the first (no pose within 0.5 m of a pose of the other lap),
    one scan of 181 beams (FLASER's 1 degree fan, cm resolution, 10 m) every ``step`` metres."""
    from lidar_nav_envs.geometry import Primitives, ray_cast
    from lidar_nav_envs.readers import RecordedScans, flaser_geometry
    from lidar_nav_envs.worlds import rectangular_walls

    def lap(offset: float) -> list[tuple[float, float, float]]:
        corners = [(offset, offset), (24 - offset, offset), (24 - offset, 12 - offset)]
        corners += [(offset, 12 - offset), (offset, offset)]
        poses = []
        for (ax, ay), (bx, by) in itertools.pairwise(corners):
            n = round(math.hypot(bx - ax, by - ay) / step)
            yaw = math.atan2(by - ay, bx - ax)
            poses += [(ax + (bx - ax) * k / n, ay + (by - ay) * k / n, yaw) for k in range(n)]
        return poses

    clutter = [
        [12, 6, 4, 2, 0],
        [4, 6, 0.5, 0.3, 0.4],
        [20, 3, 0.4, 0.4, 0],
        [18, 9.5, 0.6, 0.3, 1],
    ]
    world = Primitives(
        np.vstack([rectangular_walls((0, 0, 24, 12), 0.2), clutter]), np.zeros((0, 3))
    )
    poses = np.array(lap(1.5) + lap(2.7))
    poses[:, 2] = np.unwrap(poses[:, 2])
    first, increment = flaser_geometry(181)
    angles = first + increment * np.arange(181)
    ranges = []
    for x, y, yaw in poses:
        directions = np.column_stack([np.cos(yaw + angles), np.sin(yaw + angles)])
        distance, _ = ray_cast(np.array([x, y]), directions, world, 10.0)
        ranges.append(np.where(np.isfinite(distance), np.round(distance, 2), 0.0))
    return RecordedScans(
        ranges=np.array(ranges), angles=angles, max_range=10.0, poses=poses, source="two-laps"
    )
