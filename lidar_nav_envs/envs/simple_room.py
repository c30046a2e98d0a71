"""SimpleRoom-v0: reach the only pole in a rectangular room."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from lidar_nav_envs.envs.lidar_nav_env import LidarNavEnv
from lidar_nav_envs.envs.lidar_nav_vector_env import LidarNavVectorEnv
from lidar_nav_envs.seeds import scaled, uniform
from lidar_nav_envs.task import START_BATCH, inflation_margins, start_area
from lidar_nav_envs.worlds.simple_room import SimpleRoomConfig
from lidar_nav_envs.worlds.world import rectangular_walls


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
    With ``numeric_info=True`` every value is a number or an array: ``event`` is then the
    event's code, its index in :data:`lidar_nav_envs.task.EVENTS` (0 none, 1 reached,
    2 collision).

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
    - ``numeric_info``: give ``info["event"]`` as the event's code (an ``int``, its index in
      :data:`lidar_nav_envs.task.EVENTS`) instead of its name (default ``False``), so that every
      info value is a number or an array: what libraries that read each info key into a tensor
      need (TorchRL's ``GymEnv(id, num_envs=N)``).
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

    See :class:`~lidar_nav_envs.envs.LidarNavVectorEnv` (arguments, autoreset, seeding). Its
    resets are batched: each sub-env draws its room's and start pose's numbers from its own
    ``np_random`` (as :meth:`SimpleRoomEnv.reset` does), and the walls, configuration spaces
    and start checks of all the rooms reset at once are computed together."""

    env_class = SimpleRoomEnv

    def _reset_in_batch(
        self, indices: np.ndarray, seeds: list[int | None]
    ) -> tuple[np.ndarray, list[int | None]]:
        room, task, kernels = self.room, self.task, self._kernels
        if type(room) is not SimpleRoomConfig or kernels is None:
            return indices, seeds
        n, count = len(indices), min(START_BATCH, task.max_start_attempts)
        draws, unit = np.empty((n, 4)), np.empty((n, count, 2))
        room_seeds, states = np.empty(n, dtype=np.int64), []
        for k, (i, seed) in enumerate(zip(indices, seeds, strict=True)):
            env = self.envs[i]
            if seed is not None:
                gym.Env.reset(env, seed=seed)  # the seeding of the sub-env's own reset
            states.append(env.np_random.bit_generator.state)
            room_seeds[k] = env._draw_room_seed()
            draws[k] = room.draw(np.random.default_rng(int(room_seeds[k])))
            env.np_random.random(out=unit[k])  # sample_start_pose's first candidates
        bounds = np.zeros((n, 4))
        bounds[:, 2:] = draws[:, :2]
        walls = rectangular_walls(bounds, room.wall_thickness)
        poles = np.empty((n, 1, 3))
        poles[:, 0, :2], poles[:, 0, 2] = draws[:, 2:], room.pole_diameter / 2
        low, high = start_area(bounds, task)
        points = scaled(unit, low[:, None], high[:, None])
        # numpy's cosines and sines of the wall yaws, as the single env computes them
        cos, sin = np.cos(walls[0, :, 4]), np.sin(walls[0, :, 4])
        cos_n, sin_n = np.tile(cos, (n, 1)), np.tile(sin, (n, 1))
        found = np.empty(n, dtype=np.int64)
        target = len(cos)  # make_world's primitive index of the pole: after the walls
        kernels.first_start_candidates(
            points, walls, cos_n, sin_n, poles, target, task.robot_radius,
            task.robot_radius + task.start_clearance, task.min_start_distance, found,
        )  # fmt: skip
        for k in np.flatnonzero(found < 0):  # no start in the first candidates: one by one
            self.envs[indices[k]].np_random.bit_generator.state = states[k]
        done = np.flatnonzero(found >= 0)
        if len(done):
            self._load_rooms(indices[done], room_seeds[done], walls[done], (cos, sin),
                             poles[done], points[done, found[done]])  # fmt: skip
        left = np.flatnonzero(found < 0)
        return indices[left], [seeds[k] for k in left]

    def _load_rooms(self, rows, room_seeds, walls, wall_trig, poles, starts) -> None:
        """Start the sub-envs ``rows`` in the rooms of ``walls`` ``(R, 4, 5)`` and ``poles``
        ``(R, 1, 3)`` at the positions ``starts`` ``(R, 2)``, each with its heading drawn
        from its ``np_random`` as :func:`~lidar_nav_envs.task.sample_start_pose` does."""
        task, n, nw = self.task, len(rows), walls.shape[1]
        cos, sin = wall_trig
        for k, i in enumerate(rows):
            env = self.envs[i]
            env._room_seed = int(room_seeds[k])
            self._poses[i, :2] = starts[k]
            self._poses[i, 2] = uniform(env.np_random, -math.pi, math.pi)
            self._paths[i] = None
        self._room_seeds[rows], self._targets_proposed[rows] = room_seeds, 0
        self._unloaded[rows] = True
        self._target_is_box[rows] = False
        self._target_shape[rows, :3] = poles[:, 0]
        self._target_position[rows] = poles[:, 0, :2]
        scene = self._scenes
        scene.fit(nw, 1)
        scene.boxes[rows, :nw], scene.box_cos[rows, :nw], scene.box_sin[rows, :nw] = walls, cos, sin
        seen = 1 if self.envs[0].target_in_scan else 0
        scene.circles[rows, :seen] = poles[:, :seen]
        scene.counts[rows] = nw, seen
        margins = inflation_margins(nw + 1, nw, task)  # as configuration_space's
        grown = np.flatnonzero(margins[:nw] > 0)  # inflate's grown boxes
        nb, nc = nw + len(grown), 4 * len(grown) + 1
        space = self._spaces
        space.fit(nb, nc)
        source = np.empty((n, nb + nc), dtype=np.int64)
        self._kernels.inflate_rooms(
            walls, np.tile(cos, (n, 1)), np.tile(sin, (n, 1)), poles, margins, grown, rows,
            space.boxes, space.circles, source,
        )  # fmt: skip
        yaws = space.boxes[rows[0], :nb, 4]
        space.box_cos[rows, :nb], space.box_sin[rows, :nb] = np.cos(yaws), np.sin(yaws)
        space.counts[rows] = nb, nc
        self._fit_is_target(nb + nc)
        self._is_target[rows, : nb + nc] = source == nw
