"""OracleObservation: privileged state as the observation, the ceiling for any encoder."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lidar_nav_envs.geometry import ray_cast, rotate

ORACLE_DIRECTIONS = 8


class OracleObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """The target pole in the robot frame and the free distance in 8 directions.

    Observation: ``Box(float32, (2 + 8,))``: the target's centre ``(x, y)`` in the robot frame
    (metres), then the exact distance from the robot centre to the nearest obstacle along the
    robot-frame directions 0, 45, ..., 315 degrees (metres, up to the lidar's range; the target
    counts as an obstacle). Computed from the env's world description and the robot pose (the
    documented ``world`` and ``robot_pose`` accessors), never from the scan: this is privileged
    information no sensor gives, which makes a TD3 agent on it the ceiling for any encoder at
    the same training budget.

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
        extent = math.ceil(base.room.max_extent)
        self.max_range = float(base.lidar.max_range)
        angles = np.arange(ORACLE_DIRECTIONS) * (2 * math.pi / ORACLE_DIRECTIONS)
        self._directions = np.column_stack([np.cos(angles), np.sin(angles)])
        low = np.array([-extent, -extent] + [0.0] * ORACLE_DIRECTIONS, dtype=np.float32)
        high = np.array([extent, extent] + [self.max_range] * ORACLE_DIRECTIONS, dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def observation(self, observation):
        base = self.env.unwrapped
        world, pose = base.world, base.robot_pose
        offset = world.target_position - pose[:2]
        cos, sin = math.cos(pose[2]), math.sin(pose[2])
        target = [cos * offset[0] + sin * offset[1], -sin * offset[0] + cos * offset[1]]
        distances, _ = ray_cast(
            pose[:2], rotate(self._directions, pose[2]), world.obstacles, self.max_range
        )
        free = np.minimum(distances, self.max_range)
        return np.concatenate([target, free]).astype(np.float32)
