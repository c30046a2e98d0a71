"""Room generators and the world description they return."""

from lidar_nav_envs.worlds.cluttered_room import ClutteredRoomConfig
from lidar_nav_envs.worlds.simple_room import SimpleRoomConfig
from lidar_nav_envs.worlds.world import World, WorldGenerationError, make_world, rectangular_walls

__all__ = [
    "ClutteredRoomConfig",
    "SimpleRoomConfig",
    "World",
    "WorldGenerationError",
    "make_world",
    "rectangular_walls",
]
