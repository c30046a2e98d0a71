"""The environments, one per file."""

from lidar_nav_envs.envs.cluttered_room import ClutteredRoomEnv
from lidar_nav_envs.envs.lidar_nav_env import LidarNavEnv
from lidar_nav_envs.envs.real_scan_replay import RealScanReplayEnv, ReplayConfig
from lidar_nav_envs.envs.simple_room import SimpleRoomEnv

__all__ = ["ClutteredRoomEnv", "LidarNavEnv", "RealScanReplayEnv", "ReplayConfig", "SimpleRoomEnv"]
