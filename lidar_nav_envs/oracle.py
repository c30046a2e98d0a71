"""The oracle's privileged state: the target in the robot frame and the free distances in 8
directions, from the world description and the robot pose, never from a sensor.

:class:`lidar_nav_envs.wrappers.OracleObservation` observes it in one env; the native vector env
(``gymnasium.make_vec(id, observation="oracle")``) computes it for all its sub-envs with the same
:func:`oracle_state`.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from lidar_nav_envs.geometry import FloatArray, Primitives, first_hits, rotate

ORACLE_DIRECTIONS = 8

ORACLE_UNIT_DIRECTIONS = np.column_stack(
    [
        np.cos(np.arange(ORACLE_DIRECTIONS) * (2 * math.pi / ORACLE_DIRECTIONS)),
        np.sin(np.arange(ORACLE_DIRECTIONS) * (2 * math.pi / ORACLE_DIRECTIONS)),
    ]
)
"""The robot-frame unit vectors along which the oracle measures free distances: 0, 45, ...,
315 degrees, ``(8, 2)``."""
ORACLE_UNIT_DIRECTIONS.setflags(write=False)


def oracle_space(max_extent: float, max_range: float) -> spaces.Box:
    """The oracle observation's space for rooms at most ``max_extent`` metres across and a
    lidar of ``max_range`` metres (see :class:`lidar_nav_envs.wrappers.OracleObservation`)."""
    extent = math.ceil(max_extent)
    low = np.array([-extent, -extent] + [0.0] * ORACLE_DIRECTIONS, dtype=np.float32)
    high = np.array([extent, extent] + [max_range] * ORACLE_DIRECTIONS, dtype=np.float32)
    return spaces.Box(low, high, dtype=np.float32)


def oracle_state(
    target_relative: FloatArray, pose: FloatArray, obstacles: Primitives, max_range: float
) -> np.ndarray:
    """The oracle observation ``(10,)`` float32 of a robot at ``pose`` ``(x, y, yaw)`` (world
    frame) among ``obstacles`` (every obstacle, the target included), the target's centre at
    ``target_relative`` ``(2,)`` in the robot frame; distances in metres, up to ``max_range``.
    The one computation of the oracle wrapper and of the native vector env's oracle."""
    directions = rotate(ORACLE_UNIT_DIRECTIONS, float(pose[2]))
    distances, _ = first_hits(pose[:2], directions, obstacles, max_range)
    return np.concatenate([target_relative, np.minimum(distances, max_range)]).astype(np.float32)
