"""A native vector env of the simulated navigation envs: all robots stepped in arrays.

``gymnasium.make_vec("SimpleRoom-v0", num_envs=N, vectorization_mode="vector_entry_point")``
builds one (see :mod:`lidar_nav_envs.registration`). Sub-env ``i`` is a
:class:`~lidar_nav_envs.envs.LidarNavEnv` of the same arguments, which draws its rooms and start
poses from its own ``np_random`` (with its own code, or its own numbers and the rest batched
where the room type has batched resets: SimpleRoom); the vector env moves every robot, casts
every scan and builds rewards and infos for all of them in one compiled call each (numba, the
``[fast]`` extra), or with the sub-envs' own numpy code where numba is missing.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from lidar_nav_envs import seeds as seed_streams
from lidar_nav_envs._optional import compiled_kernels
from lidar_nav_envs.envs.lidar_nav_env import LidarNavEnv
from lidar_nav_envs.oracle import oracle_space, oracle_state
from lidar_nav_envs.rendering import PathSketch
from lidar_nav_envs.sensor import LidarConfig
from lidar_nav_envs.sim.analytic import AnalyticBackend, PackedLayouts
from lidar_nav_envs.task import EVENTS, TaskConfig, target_gap

EVENT_NAMES = np.array(EVENTS, dtype=object)
"""Event names by event code (the order of :data:`lidar_nav_envs.task.EVENTS`)."""

INFO_KEYS = (
    "event",
    "is_success",
    "action_clipped",
    "robot_pose",
    "target_position",
    "target_relative",
    "target_gap",
    "targets_proposed",
    "room_seed",
)


def _row(batch: Any, i: int) -> Any:
    """Sub-env ``i``'s observation in a batch (an array, or a dict of arrays)."""
    if isinstance(batch, dict):
        return {key: value[i] for key, value in batch.items()}
    return batch[i]


class LidarNavVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` robots of one room type, stepped together (analytic backend only).

    ## Arguments
    ``num_envs`` (at least 1), then the single env's keyword arguments (``room``, ``lidar``,
    ``task``, ``goal_in_observation``, ``target_in_scan``, ``numeric_info``, ``render_mode``; see
    :class:`~lidar_nav_envs.envs.SimpleRoomEnv`) with ``backend="analytic"`` (the default here;
    ``"pybullet"`` is refused: use ``vectorization_mode="sync"`` for it), and
    ``max_episode_steps`` (as ``gymnasium.make``'s time limit: truncated after that many steps).
    ``use_numba`` is :class:`~lidar_nav_envs.sim.analytic.AnalyticBackend`'s: ``None`` uses
    numba where installed, ``False`` the numpy code of the sub-envs (slower, same results).
    ``autoreset_mode``: ``AutoresetMode.NEXT_STEP`` (the default) or ``AutoresetMode.SAME_STEP``
    (or their values, ``"NextStep"``, ``"SameStep"``); see Autoreset. ``oracle``: observe
    :class:`~lidar_nav_envs.wrappers.OracleObservation`'s privileged state instead of the scan,
    computed by the env itself (a wrapper could not give ``SAME_STEP``'s final observations:
    their rooms are gone after the reset); no scan is cast then, so ``render`` draws no lidar
    points. ``gymnasium.make_vec(id, observation="oracle", ...)`` builds it.

    ## Spaces
    ``single_observation_space`` and ``single_action_space`` are the single env's; the batched
    spaces stack ``num_envs`` of them.

    ## Autoreset
    ``metadata["autoreset_mode"]`` is the ``autoreset_mode`` argument. ``NEXT_STEP``
    (gymnasium's default): after a step that ends sub-env ``i``'s episode, the next ``step``
    resets it (its action is ignored) and returns its first observation with reward 0,
    ``terminated`` and ``truncated`` False and its reset info. ``SAME_STEP`` (as
    ``SyncVectorEnv(..., autoreset_mode=SAME_STEP)``): the step that ends the episode resets the
    sub-env at once and returns its reward and flags with the new episode's first observation
    and reset info; the episode's last observation is ``info["final_obs"][i]`` (an object array,
    ``None`` for the others, mask ``info["_final_obs"]``) and its last info is in
    ``info["final_info"]`` (the keys below, each masked to the ended sub-envs; mask
    ``info["_final_info"]``). The sensor noise of the new episodes' first scans is drawn after
    that of every sub-env's step scan. The batched observation wrappers of this package accept
    both modes.

    ## Seeding
    As gymnasium's vector envs: ``reset(seed=s)`` resets sub-env ``i`` with ``s + i``; a list
    gives each sub-env its seed. Sub-env ``i`` then draws the same rooms and start poses as
    ``gymnasium.make(id).reset(seed=s + i)``, and with the sensor's noise off every observation,
    reward, termination, truncation and info agrees with that env's for the same actions. The
    sensor noise of all sub-envs comes from one generator, seeded with
    ``[seed of sub-env 0, seeds.VECTOR_SENSOR_NOISE]``: with noise on, the episodes agree in
    distribution.

    ## Infos
    The single env's keys, batched as ``SyncVectorEnv`` batches them (``event`` an object
    array of names, or with ``numeric_info=True`` an ``int64`` array of event codes;
    ``robot_pose`` ``(N, 3)``, ...), each with its ``_key`` mask (all True).

    ## Sub-envs
    ``envs`` holds the sub-envs, whose state (pose, room, last scan, counters) the vector env
    keeps in its own arrays while it steps: read it with ``get_attr``, ``call`` or ``render``,
    which bring it up to date first, not from ``envs[i]`` directly.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": 5,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    env_class: ClassVar[type[LidarNavEnv]]

    def __init__(
        self,
        num_envs: int = 1,
        *,
        room: Any = None,
        lidar: LidarConfig | Mapping[str, Any] | None = None,
        task: TaskConfig | Mapping[str, Any] | None = None,
        backend: str = "analytic",
        goal_in_observation: bool | None = None,
        target_in_scan: bool = True,
        numeric_info: bool = False,
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        use_numba: bool | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        oracle: bool = False,
    ) -> None:
        name = type(self).__name__
        if oracle not in (True, False):
            raise ValueError(f"{name}: oracle must be True or False, got {oracle!r}")
        modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
        if autoreset_mode not in modes and autoreset_mode not in [m.value for m in modes]:
            raise ValueError(
                f"{name}: autoreset_mode must be AutoresetMode.NEXT_STEP or SAME_STEP (or "
                f"{[m.value for m in modes]}), got {autoreset_mode!r}"
            )
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"{name}: num_envs must be a positive integer, got {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"{name}: num_envs must be at least 1, got {num_envs}")
        if backend != "analytic":
            raise ValueError(
                f"{name} steps the analytic backend only, not backend={backend!r}: use "
                "backend='analytic', or vectorization_mode='sync' for a vector env of "
                f"{backend!r} envs"
            )
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"{name}: max_episode_steps must be None or a positive integer, "
                f"got {max_episode_steps!r}"
            )
        self.num_envs = int(num_envs)
        self.envs: list[LidarNavEnv] = [
            self.env_class(
                room=room,
                lidar=lidar,
                task=task,
                backend=AnalyticBackend(use_numba=use_numba),
                goal_in_observation=goal_in_observation,
                target_in_scan=target_in_scan,
                numeric_info=numeric_info,
                render_mode=render_mode,
            )
            for _ in range(self.num_envs)
        ]
        first = self.envs[0]
        self.room, self.lidar, self.task = first.room, first.lidar, first.task
        self.goal_in_observation = first.goal_in_observation
        self.numeric_info = first.numeric_info
        self.render_mode = render_mode
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.use_numba = use_numba
        self.oracle = bool(oracle)
        self.single_observation_space = (
            oracle_space(self.room.max_extent, self.lidar.max_range)
            if self.oracle
            else first.observation_space
        )
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

        n = self.num_envs
        self._kernels = compiled_kernels() if use_numba is not False else None
        self._scenes = PackedLayouts(n)
        self._spaces = PackedLayouts(n)
        self._is_target = np.zeros((n, 0), dtype=bool)
        self._target_is_box = np.zeros(n, dtype=bool)
        self._target_shape = np.zeros((n, 5))
        self._target_position = np.zeros((n, 2))
        self._poses = np.zeros((n, 3))
        self._targets_proposed = np.zeros(n, dtype=np.int64)
        self._room_seeds = np.full(n, -1, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._unloaded = np.zeros(n, dtype=bool)  # reset in a batch, room not yet built
        self._distances = np.full((n, self.lidar.num_beams), np.inf)
        self._scans: np.ndarray | None = None
        self._paths: list[PathSketch | None] = [None] * n
        self._everyone = np.arange(n, dtype=np.int64)
        self._rewards_by_event = np.array(self.task.event_rewards)
        self._mount = np.array([self.lidar.mount_x, self.lidar.mount_y])
        self._compiled_scan = self._kernels is not None and self.lidar.full_circle
        self._first_beam = self.lidar.angle_min + np.radians(self.lidar.mount_yaw_deg)
        self._started = False
        self._synced = True

    # -- gymnasium API ------------------------------------------------------------------------
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ):
        seeds = self._sub_seeds(seed)
        if seeds[0] is not None:
            self.np_random = seed_streams.stream(seeds[0], seed_streams.VECTOR_SENSOR_NOISE)
            self._np_random_seed = seeds[0]
        self._reset_envs(self._everyone, seeds, options)
        self._autoreset[:] = False
        self._started = True
        codes = np.zeros(self.num_envs, dtype=np.int8)
        return self._observe(), self._infos(codes, np.zeros(self.num_envs, dtype=bool))

    def step(self, actions):
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        targets, clipped = self._check_actions(actions)
        resetting = np.flatnonzero(self._autoreset)
        moving = ~self._autoreset
        clipped &= moving
        codes = self._move(targets, moving)
        self._targets_proposed[moving] += 1
        terminated = codes != 0
        truncated = ~terminated & (self._targets_proposed >= self.task.max_targets)
        if self.max_episode_steps is not None:
            truncated |= self._targets_proposed >= self.max_episode_steps
        terminated &= moving
        truncated &= moving
        rewards = np.where(moving, self._rewards_by_event[codes], 0.0)
        if self.autoreset_mode is AutoresetMode.SAME_STEP:
            observations, infos = self._end_and_restart(terminated | truncated, codes, clipped)
            return observations, rewards, terminated, truncated, infos
        if len(resetting):
            self._reset_envs(resetting, [None] * len(resetting), None)
        self._autoreset = terminated | truncated
        observations = self._observe()
        return observations, rewards, terminated, truncated, self._infos(codes, clipped)

    def _end_and_restart(
        self, ended: np.ndarray, codes: np.ndarray, clipped: np.ndarray
    ) -> tuple[Any, dict[str, Any]]:
        """SAME_STEP: every sub-env's observation and info after its move, then the sub-envs
        ``ended`` reset, their last observation and info moved to ``final_obs``/``final_info``."""
        final_observations = self._observe()
        final_infos = self._infos(codes, clipped)
        rows = np.flatnonzero(ended)
        if not len(rows):
            return final_observations, final_infos
        self._reset_envs(rows, [None] * len(rows), None)
        observations = self._observe(rows, final_observations)
        infos = self._infos(np.where(ended, 0, codes), clipped & ~ended)
        infos["final_obs"] = np.full(self.num_envs, None, dtype=object)
        for i in rows:
            infos["final_obs"][i] = _row(final_observations, i)
        infos["final_info"] = {}
        for key in INFO_KEYS:
            value = final_infos[key]
            empty = None if value.dtype == object else 0
            infos["final_info"][key] = np.where(
                ended.reshape(-1, *[1] * (value.ndim - 1)), value, np.array(empty, value.dtype)
            )
            infos["final_info"][f"_{key}"] = ended.copy()
        infos["_final_obs"], infos["_final_info"] = ended.copy(), ended.copy()
        return observations, infos

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        self._sync()
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Attribute ``name`` of every sub-env (their state brought up to date first)."""
        self._sync()
        return tuple(getattr(env, name) for env in self.envs)

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call method ``name`` of every sub-env (or read it, if it is not callable)."""
        self._sync()
        out = []
        for env in self.envs:
            attribute = getattr(env, name)
            out.append(attribute(*args, **kwargs) if callable(attribute) else attribute)
        return tuple(out)

    # -- resets --------------------------------------------------------------------------------
    def _sub_seeds(self, seed: Any) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(n)]
        if isinstance(seed, (list, tuple)) and len(seed) == n:
            return [None if s is None else int(s) for s in seed]
        raise ValueError(
            f"seed must be None, an int (sub-env i gets seed + i) or a list of {n} seeds, "
            f"got {seed!r}"
        )

    def _reset_envs(
        self, indices: np.ndarray, seeds: Sequence[int | None], options: dict[str, Any] | None
    ) -> None:
        """New episodes for the sub-envs ``indices``, each drawn by the sub-env's own code (or
        its numbers drawn so and the rest computed for all at once, where the room type has a
        batched reset: :meth:`_reset_in_batch`)."""
        # the oracle reads every sub-env's room each step: build them at once, one by one
        if options is None and self._kernels is not None and not self.oracle and len(indices):
            indices, seeds = self._reset_in_batch(np.asarray(indices), list(seeds))
        for i, seed in zip(indices, seeds, strict=True):
            env = self.envs[i]
            env._begin_episode(seed, options)
            world = env.world
            self._poses[i] = env._pose
            self._room_seeds[i] = env._room_seed
            self._targets_proposed[i] = 0
            self._paths[i] = None
            self._unloaded[i] = False
            obstacles, target = world.obstacles, world.target
            self._target_is_box[i] = target < obstacles.num_boxes
            if self._target_is_box[i]:
                self._target_shape[i] = obstacles.boxes[target]
            else:
                self._target_shape[i, :3] = obstacles.circles[target - obstacles.num_boxes]
            self._target_position[i] = self._target_shape[i, :2]
            if self._kernels is not None:
                scene, space = env.backend.layouts
                self._scenes.set(i, scene)
                self._spaces.set(i, space)
                pieces = len(env._space.is_target)
                self._fit_is_target(pieces)
                self._is_target[i, :pieces] = env._space.is_target
        self._synced = False

    def _reset_in_batch(
        self, indices: np.ndarray, seeds: list[int | None]
    ) -> tuple[np.ndarray, list[int | None]]:
        """Reset what of ``indices`` the room type can reset in one batch (the compiled
        kernels in use, no reset options): each sub-env draws the numbers of its episode from
        its own ``np_random`` as its ``reset`` would, the rooms, configuration spaces and start
        checks are computed for all at once, and the sub-envs' own rooms are built only when
        they are read (:meth:`_sync`). Returns the indices and seeds left to reset one by one;
        here: all of them (a room type with a batched reset overrides this)."""
        return indices, seeds

    def _fit_is_target(self, pieces: int) -> None:
        """Grow the padding of the configuration spaces' target flags to ``pieces``."""
        if pieces > self._is_target.shape[1]:
            grown = np.zeros((self.num_envs, 2 * pieces), dtype=bool)
            grown[:, : self._is_target.shape[1]] = self._is_target
            self._is_target = grown

    # -- the step ------------------------------------------------------------------------------
    def _check_actions(self, actions: Any) -> tuple[np.ndarray, np.ndarray]:
        """Targets ``(N, 2)`` clipped to the action box (metres, robot frame), and which were."""
        raw = np.asarray(actions)
        if raw.dtype.kind not in "iuf":
            raise ValueError(
                f"actions must be numeric (a float array of shape ({self.num_envs}, 2)), "
                f"got dtype {raw.dtype}"
            )
        if raw.shape != (self.num_envs, 2):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, 2): one target (x forward, y left) "
                f"in metres in each robot's frame; got shape {raw.shape}"
            )
        targets = raw.astype(np.float64)
        if not np.all(np.isfinite(targets)):
            bad = int(np.flatnonzero(~np.isfinite(targets).all(axis=1))[0])
            raise ValueError(
                f"actions must be finite, got {targets[bad].tolist()} for sub-env {bad}"
            )
        limit = self.task.action_limit
        clipped_targets = np.minimum(np.maximum(targets, -limit), limit)
        return clipped_targets, (clipped_targets != targets).any(axis=1)

    def _move(self, targets: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """Move the robots ``moving`` to their targets; their event codes (0 for the rest)."""
        codes = np.zeros(self.num_envs, dtype=np.int8)
        if self.render_mode is not None:
            self._sketch_paths(targets, moving)
        if self._kernels is not None:
            self._kernels.move_robots(
                self._poses, targets, moving, *self._spaces.args(), self._is_target, codes
            )
        else:
            for i in np.flatnonzero(moving):
                env = self.envs[i]
                env._pose = self._poses[i].copy()
                codes[i] = EVENTS.index(env._move(float(targets[i, 0]), float(targets[i, 1])))
                self._poses[i] = env._pose
        self._synced = False
        return codes

    def _sketch_paths(self, targets: np.ndarray, moving: np.ndarray) -> None:
        """Remember each moving robot's path for ``render`` (drawing only)."""
        for i in np.flatnonzero(moving):
            x, y, yaw = self._poses[i]
            tx, ty = targets[i]
            cos, sin = np.cos(yaw), np.sin(yaw)
            end = np.array([x + cos * tx - sin * ty, y + sin * tx + cos * ty])
            self._paths[i] = PathSketch(np.array([x, y]), end, "none")

    def _observe(self, rows: np.ndarray | None = None, previous: Any = None):
        """Every robot's scan (and goal), the sensor noise drawn for all at once; with ``rows``,
        only those robots' (the others' taken from the observation ``previous``)."""
        rows = self._everyone if rows is None else rows
        self._relative, self._gap = self._target_geometry()
        if self.oracle:
            return self._observe_oracle(rows, previous)
        if self._compiled_scan:
            origins = self._poses[:, :2]
            if self._mount.any():
                origins = np.array([env._sensor_origin() for env in self._synced_envs()])
            self._kernels.cast_fans(
                origins, self._poses[:, 2], rows, self.lidar.beam_directions,
                self._first_beam, self.lidar.angle_increment, *self._scenes.args(),
                self.lidar.max_range, self._distances,
            )  # fmt: skip
        else:
            envs = self._synced_envs()
            for i in rows:
                self._distances[i] = envs[i]._distances()
        distances = self._distances if rows is self._everyone else self._distances[rows]
        measured = self.lidar.measure_batch(distances, self.np_random, self._kernels)
        if previous is None:
            scans = measured
        else:
            scans = (previous["scan"] if self.goal_in_observation else previous).copy()
            scans[rows] = measured
        self._scans = scans
        if not self.goal_in_observation:
            return scans
        return {"goal": self._relative.astype(np.float32), "scan": scans}  # the space's order

    def _observe_oracle(self, rows: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
        """The oracle observations of the robots ``rows`` (the others' from ``previous``),
        each the single env's :func:`~lidar_nav_envs.oracle.oracle_state` (the rooms are the
        sub-envs' own: the oracle's resets are not batched)."""
        out = np.empty(self.observation_space.shape, dtype=np.float32)
        if previous is not None:
            out[:] = previous
        for i in rows:
            world = self.envs[i].world
            out[i] = oracle_state(
                self._relative[i], self._poses[i], world.obstacles, self.lidar.max_range
            )
        return out

    def _target_geometry(self) -> tuple[np.ndarray, np.ndarray]:
        """Each target in its robot's frame ``(N, 2)`` and its gap to the robot's disc ``(N,)``."""
        relative, gap = np.empty((self.num_envs, 2)), np.empty(self.num_envs)
        if self._kernels is not None:
            self._kernels.target_geometry(
                self._poses, self._target_is_box, self._target_shape, self.task.robot_radius,
                relative, gap,
            )  # fmt: skip
            return relative, gap
        for i, env in enumerate(self._synced_envs()):
            relative[i] = env._target_relative()
            gap[i] = target_gap(env.world, self._poses[i, :2], self.task.robot_radius)
        return relative, gap

    def _infos(self, codes: np.ndarray, clipped: np.ndarray) -> dict[str, Any]:
        info = {
            "event": codes.astype(np.int64) if self.numeric_info else EVENT_NAMES[codes],
            "is_success": codes == 1,
            "action_clipped": clipped,
            "robot_pose": self._poses.copy(),
            "target_position": self._target_position.copy(),
            "target_relative": self._relative,
            "target_gap": self._gap,
            "targets_proposed": self._targets_proposed.copy(),
            "room_seed": self._room_seeds.copy(),
        }
        for key in INFO_KEYS:
            info[f"_{key}"] = np.ones(self.num_envs, dtype=bool)
        return info

    # -- the sub-envs' own state (rendering, get_attr, the numpy path) -------------------------
    def _synced_envs(self) -> list[LidarNavEnv]:
        self._sync()
        return self.envs

    def _sync(self) -> None:
        """Write the robots' poses, counters, scans and paths back into the sub-envs."""
        if self._synced:
            return
        for i in np.flatnonzero(self._unloaded):  # reset in a batch: build the rooms now
            env = self.envs[i]
            room_seed = int(self._room_seeds[i])
            env._load_episode(env.room_of(room_seed), room_seed, self._poses[i].copy())
        self._unloaded[:] = False
        for i, env in enumerate(self.envs):
            env._pose = self._poses[i].copy()
            env._targets_proposed = int(self._targets_proposed[i])
            env._episode_over = bool(self._autoreset[i])
            if self._scans is not None:
                env._last_scan = self._scans[i]
            env._last_path = self._paths[i]
        self._synced = True
