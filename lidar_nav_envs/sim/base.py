"""What every lidar backend provides: ray casts in the scene and in configuration space."""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from lidar_nav_envs.geometry import FloatArray, Primitives
from lidar_nav_envs.sensor import LidarConfig


@runtime_checkable
class LidarBackend(Protocol):
    """A ray caster over one loaded world.

    ``load`` receives two primitive sets built from the same world description: the scene (the
    obstacles the lidar sees) and the configuration space (every obstacle inflated by the robot
    radius, the target by the robot radius plus the reach distance; see
    :func:`lidar_nav_envs.geometry.inflate`). Casting a ray from the robot centre to its target
    in configuration space gives the first event along the straight path.
    """

    name: str

    def load(self, scene: Primitives, configuration_space: Primitives) -> None:
        """Replace the loaded world (called on every reset)."""
        ...

    def cast_scan(self, origin: FloatArray, yaw: float, lidar: LidarConfig) -> FloatArray:
        """One scan: distance (metres) from the sensor at ``origin`` (world frame) along each of
        ``lidar``'s beams, turned by the robot's yaw ``yaw`` (the mounting yaw is part of the
        beam angles), to the first scene hit; ``inf`` where nothing is hit within
        ``lidar.max_range``."""
        ...

    def cast_path(self, start: FloatArray, end: FloatArray) -> tuple[float, int]:
        """First configuration-space hit on the segment ``start -> end``.

        Returns ``(distance from start in metres, configuration-space primitive index)``, or
        ``(inf, -1)`` where the segment is free. A backend with obstacles of its own (a map)
        reports them with an index past the configuration space's primitives.
        """
        ...

    def close(self) -> None:
        """Release simulator resources; the backend may be loaded again afterwards."""
        ...


def segment_direction(start: FloatArray, end: FloatArray) -> tuple[FloatArray, float]:
    """Unit direction and length of the segment ``start -> end`` (direction +x if empty).

    The length is ``sqrt(dx * dx + dy * dy)``, not ``math.hypot``: compiled code (the vector
    env's step) then computes the same bits (Python's ``hypot`` and libm's differ in the last
    bit)."""
    dx, dy = float(end[0]) - float(start[0]), float(end[1]) - float(start[1])
    length = math.sqrt(dx * dx + dy * dy)
    if length == 0.0:
        return np.array([1.0, 0.0]), 0.0
    return np.array([dx / length, dy / length]), length
