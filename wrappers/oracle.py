"""OracleObservation: privileged state as the observation, the ceiling for any encoder."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from lidar_nav_envs.oracle import oracle_space, oracle_state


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
