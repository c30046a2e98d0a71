"""OracleObservation: privileged state as the observation, the ceiling for any encoder."""

from __future__ import annotations

import math

import gymnasium as gym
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
    lidar of ``max_range`` metres (see :class:`OracleObservation`)."""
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
    The one computation of :class:`OracleObservation` and of the native vector env's oracle."""
    directions = rotate(ORACLE_UNIT_DIRECTIONS, float(pose[2]))
    distances, _ = first_hits(pose[:2], directions, obstacles, max_range)
    return np.concatenate([target_relative, np.minimum(distances, max_range)]).astype(np.float32)


class OracleObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """The target pole in the robot frame and the free distance in 8 directions.

    Observation: ``Box(float32, (2 + 8,))``: the target's centre ``(x, y)`` in the robot frame
    (metres), then the exact distance from the robot centre to the nearest obstacle along the
    robot-frame directions 0, 45, ..., 315 degrees (metres, up to the lidar's range; the target
    counts as an obstacle). Computed from the env's world description and the robot pose (the
    documented ``world`` and ``robot_pose`` accessors), never from the scan: this is privileged
    information no sensor gives, which makes a TD3 agent on it the ceiling for any encoder at
    the same training budget. The native vector env computes the same observation for all its
    sub-envs itself (``gymnasium.make_vec(id, observation="oracle")``).

    Args:
        env: a :class:`~lidar_nav_envs.envs.LidarNavEnv` (or a wrapper of one).
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        base = env.unwrapped
        for accessor in ("world", "robot_pose", "lidar", "room"):
            if not hasattr(type(base), accessor) and not hasattr(base, accessor):
                raise TypeError(
                    f"OracleObservation needs a lidar_nav_envs env; "
                    f"{type(base).__name__} has no {accessor!r}"
                )
        self.max_range = float(base.lidar.max_range)
        self.observation_space = oracle_space(base.room.max_extent, self.max_range)

    def observation(self, observation):
        base = self.env.unwrapped
        world, pose = base.world, base.robot_pose
        offset = world.target_position - pose[:2]
        cos, sin = math.cos(pose[2]), math.sin(pose[2])
        target = np.array([cos * offset[0] + sin * offset[1], -sin * offset[0] + cos * offset[1]])
        return oracle_state(target, pose, world.obstacles, self.max_range)
