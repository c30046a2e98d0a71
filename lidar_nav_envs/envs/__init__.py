"""The environments, one per file (each simulated one with its native vector env)."""

from lidar_nav_envs.envs.cluttered_room import ClutteredRoomEnv, ClutteredRoomVectorEnv
from lidar_nav_envs.envs.lidar_nav_env import LidarNavEnv
from lidar_nav_envs.envs.lidar_nav_vector_env import LidarNavVectorEnv
from lidar_nav_envs.envs.real_scan_replay import RealScanReplayEnv, ReplayConfig
from lidar_nav_envs.envs.simple_room import SimpleRoomEnv, SimpleRoomVectorEnv

__all__ = [
    "ClutteredRoomEnv",
    "ClutteredRoomVectorEnv",
    "LidarNavEnv",
    "LidarNavVectorEnv",
    "RealScanReplayEnv",
    "ReplayConfig",
    "SimpleRoomEnv",
    "SimpleRoomVectorEnv",
]
