"""SimpleRoom-v0: reach the only pole in a rectangular room."""

from __future__ import annotations

from lidar_nav_envs.envs.lidar_nav_env import LidarNavEnv
from lidar_nav_envs.envs.lidar_nav_vector_env import LidarNavVectorEnv
from lidar_nav_envs.worlds.simple_room import SimpleRoomConfig


class SimpleRoomEnv(LidarNavEnv):
    """## Description
    The paper's simple environment and navigation task. A disc robot with a 360 degree 2D lidar
    stands in a rectangular room (both sides uniform in [4 m, 8 m]) holding one round pole of
    0.2 m diameter. Each step the agent proposes a target position relative to the robot; the
    robot moves along the straight path to it. Reaching the pole on that path is rewarded,
    bumping into a wall (a target inside a wall or outside the room) is penalised.

    ## Action Space
    ``Box(-2, 2, (2,), float32)``: the target ``(x, y)`` in metres in the robot frame (x
    forward, y left), limited by ``task.action_limit``. Actions outside the box are clipped
    (``info["action_clipped"]`` is then ``True``); non-finite, non-numeric or wrongly shaped
    actions raise ``ValueError``.

    ## Observation Space
    ``Box(0, 10, (1080,), float32)``: the lidar ranges in metres, beam ``i`` at angle
    ``-pi + i * 2 pi / 1080`` in the robot frame (counter-clockwise, 0 = forward); ``0.0`` marks
    a beam without a valid return (see :mod:`lidar_nav_envs.sensor`). With
    ``goal_in_observation=True`` the observation is ``Dict(scan=..., goal=Box(-12, 12, (2,)))``
    where ``goal`` is the pole centre in the robot frame (metres).
    Other encodings (normalised ranges, occupancy images, VAE latents) are wrappers:
    ``gymnasium.make("SimpleRoom-v0", observation="image")``.

    ## Rewards
    ``+1`` (``task.reach_reward``) when the gap between the robot's disc (radius 0.18 m) and the
    pole's surface drops to 0.1 m (``task.reach_distance``) along the path before any collision;
    ``-1`` (``task.collision_reward``) when the disc touches a wall first; ``0`` otherwise.

    ## Starting State
    A new room per reset (drawn from ``room_seed``, itself drawn from the env's ``np_random``);
    the robot at a uniform random position at least 0.05 m from walls and 1 m from the pole
    (gaps to its disc), with a uniform random heading.

    ## Episode End
    Terminated when the pole is reached or on a collision; the robot then stays where the event
    happened. Truncated after 20 proposed targets (``task.max_targets``). After either, call
    ``reset``.

    After a step that ends neither way, the robot stands at the target facing the direction of
    travel (its heading is unchanged for a zero action).

    ## Info
    ``event`` (``"none"``, ``"reached"``, ``"collision"``), ``is_success``, ``action_clipped``,
    ``robot_pose`` (x, y, yaw in the world frame), ``target_position`` (world frame),
    ``target_relative`` (robot frame), ``target_gap`` (metres between the disc and the pole),
    ``targets_proposed`` and ``room_seed``. ``target_*`` are privileged: not observed by default.

    ## Arguments
    - ``room``: :class:`~lidar_nav_envs.worlds.SimpleRoomConfig` (or a mapping of its fields).
    - ``lidar``: :class:`~lidar_nav_envs.sensor.LidarConfig`: beams, field of view, range, mount,
      noise (default: 1080 beams, 10 m, 0.01 m range noise, 1 % dropout).
    - ``task``: :class:`~lidar_nav_envs.task.TaskConfig`: robot radius, reach distance, action
      limit, rewards, episode length, start constraints.
    - ``backend``: ``"pybullet"`` (default) or ``"analytic"`` (exact and about 30x faster), or a
      :class:`~lidar_nav_envs.sim.LidarBackend` instance.
    - ``goal_in_observation``: add the pole position to the observation (default ``False``).
    - ``target_in_scan``: whether the lidar sees the target pole (default ``True``). With
      ``False`` the pole is left out of the scan only: it is still reached (and rewarded) and
      drawn by ``render``. A *pole-blind control*: an agent trained so can only learn to
      explore the room, so an encoder whose agent does better than it carries the pole.
    - ``render_mode``: ``None`` or ``"rgb_array"`` (a top-down picture: walls, pole, robot, lidar
      end points, last path).

    ``reset(options=...)`` accepts ``room_seed`` (rebuild a given room), ``world`` (a
    :class:`~lidar_nav_envs.worlds.World` built by hand) and ``robot_pose`` (x, y, yaw).

    ## Version History
    - v0: initial release.
    """

    room_type = SimpleRoomConfig
    default_goal_in_observation = False


class SimpleRoomVectorEnv(LidarNavVectorEnv):
    """SimpleRoom-v0 as a native vector env: ``gymnasium.make_vec("SimpleRoom-v0", num_envs=N)``.

    See :class:`~lidar_nav_envs.envs.LidarNavVectorEnv` (arguments, autoreset, seeding)."""

    env_class = SimpleRoomEnv
