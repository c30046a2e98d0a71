"""Recordings made from others, for the reader and replay tests."""

from __future__ import annotations

import itertools
import math

import numpy as np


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
