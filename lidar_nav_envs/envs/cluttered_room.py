"""ClutteredRoom-v0: reach one of many poles in a room with inner walls."""

from __future__ import annotations

from lidar_nav_envs.envs.lidar_nav_env import LidarNavEnv
from lidar_nav_envs.envs.lidar_nav_vector_env import LidarNavVectorEnv
from lidar_nav_envs.worlds.cluttered_room import ClutteredRoomConfig


class ClutteredRoomEnv(LidarNavEnv):
    """## Description
    The paper's main environment with the navigation task of SimpleRoom. The room's sides are
    uniform in [5 m, 10 m]; one to three inner walls reach from the outer walls into the room and
    hide regions from the lidar; round and square poles (diameter or side uniform in
    [0.1 m, 0.4 m]) stand preferably in corners and near each other, 0.05 to 0.25 poles per
    square metre. One pole, chosen uniformly, is the target; every other pole is an obstacle.

    ## Action Space
    As SimpleRoom: ``Box(-2, 2, (2,), float32)``, a target in metres in the robot frame.

    ## Observation Space
    ``Dict(scan=Box(0, 10, (1080,), float32), goal=Box(-15, 15, (2,), float32))``: the lidar
    ranges (as SimpleRoom) and the target pole's centre in the robot frame (metres): with many
    poles the agent must be told which one to reach. ``goal_in_observation=False`` leaves the
    scan alone.

    ## Rewards
    ``+1`` for reaching the target pole (gap 0.1 m) along the path before any collision; ``-1``
    for touching a wall or any other pole first; ``0`` otherwise.

    ## Starting State
    A new room per reset; the robot at a random collision-free position from which the target is
    certified reachable (a grid search over the free space), at least 1 m from the target.

    ## Episode End
    As SimpleRoom: terminated on reaching or collision, truncated after 20 targets.

    ## Info
    As SimpleRoom.

    ## Arguments
    As SimpleRoom, with ``room`` a :class:`~lidar_nav_envs.worlds.ClutteredRoomConfig` and
    ``goal_in_observation`` defaulting to ``True``.

    ## Version History
    - v0: initial release.
    """

    room_type = ClutteredRoomConfig
    default_goal_in_observation = True


class ClutteredRoomVectorEnv(LidarNavVectorEnv):
    """ClutteredRoom-v0 as a native vector env (``gymnasium.make_vec(id, num_envs=N)``).

    See :class:`~lidar_nav_envs.envs.LidarNavVectorEnv` (arguments, autoreset, seeding)."""

    env_class = ClutteredRoomEnv
