"""The shared machinery of the simulated navigation envs (one subclass per room type)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lidar_nav_envs._validation import coerce_config
from lidar_nav_envs.geometry import FloatArray, rotate, to_world_frame
from lidar_nav_envs.rendering import PathSketch, render_top_down
from lidar_nav_envs.sensor import LidarConfig
from lidar_nav_envs.sim import LidarBackend, make_backend
from lidar_nav_envs.task import (
    EVENTS,
    ConfigurationSpace,
    Event,
    TaskConfig,
    check_pose,
    configuration_space,
    resolve_path,
    sample_start_pose,
    target_gap,
)
from lidar_nav_envs.worlds.world import World, WorldGenerationError

RESET_OPTIONS = ("room_seed", "world", "robot_pose")
ROOM_ATTEMPTS = 10
"""Rooms drawn per reset before giving up when no valid start pose exists in them."""


class LidarNavEnv(gym.Env):
    """Base class: a disc robot with a 2D lidar proposing relative targets in a generated room.

    Subclasses set :attr:`room_type` (a frozen dataclass with ``generate(rng) -> World`` and
    ``max_extent``) and :attr:`default_goal_in_observation`, and document themselves; the
    arguments are described in each subclass's docstring.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 5}
    room_type: ClassVar[type]
    default_goal_in_observation: ClassVar[bool] = False

    def __init__(
        self,
        *,
        room: Any = None,
        lidar: LidarConfig | Mapping[str, Any] | None = None,
        task: TaskConfig | Mapping[str, Any] | None = None,
        backend: str | LidarBackend = "pybullet",
        goal_in_observation: bool | None = None,
        target_in_scan: bool = True,
        numeric_info: bool = False,
        render_mode: str | None = None,
    ) -> None:
        self.room = coerce_config(self.room_type, room, "room")
        self.lidar = coerce_config(LidarConfig, lidar, "lidar")
        self.task = coerce_config(TaskConfig, task, "task")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, "
                f"got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.backend = make_backend(backend)
        if goal_in_observation is None:
            goal_in_observation = self.default_goal_in_observation
        if not isinstance(goal_in_observation, bool):
            raise TypeError(f"goal_in_observation must be a bool, got {goal_in_observation!r}")
        self.goal_in_observation = goal_in_observation
        if not isinstance(target_in_scan, bool):
            raise TypeError(f"target_in_scan must be a bool, got {target_in_scan!r}")
        self.target_in_scan = target_in_scan
        if not isinstance(numeric_info, bool):
            raise TypeError(f"numeric_info must be a bool, got {numeric_info!r}")
        self.numeric_info = numeric_info

        limit = self.task.action_limit
        self.action_space = spaces.Box(-limit, limit, shape=(2,), dtype=np.float32)
        scan_space = spaces.Box(
            0.0, self.lidar.max_range, shape=(self.lidar.num_beams,), dtype=np.float32
        )
        if goal_in_observation:
            extent = math.ceil(self.room.max_extent)
            goal_space = spaces.Box(-extent, extent, shape=(2,), dtype=np.float32)
            # gymnasium's Dict sorts its keys (goal, scan): the observations keep that order
            self.observation_space = spaces.Dict({"goal": goal_space, "scan": scan_space})
        else:
            self.observation_space = scan_space

        self._mount = np.array([self.lidar.mount_x, self.lidar.mount_y])
        self._world: World | None = None
        self._space: ConfigurationSpace | None = None
        self._pose = np.zeros(3)
        self._room_seed = -1
        self._targets_proposed = 0
        self._episode_over = False
        self._last_scan: np.ndarray | None = None
        self._last_path: PathSketch | None = None

    # -- public read-only state ---------------------------------------------------------------
    @property
    def world(self) -> World:
        """The current room (after ``reset``)."""
        if self._world is None:
            raise gym.error.ResetNeeded("call reset() first: no room has been generated yet")
        return self._world

    @property
    def robot_pose(self) -> FloatArray:
        """The robot's pose ``(x, y, yaw)`` in the world frame (metres, radians)."""
        return self._pose.copy()

    @property
    def last_scan(self) -> np.ndarray | None:
        """The scan measured last (after ``reset`` or ``step``): ranges in metres in the sensor
        frame, ``0.0`` = no return, noise included (a copy); ``None`` before the first reset."""
        return None if self._last_scan is None else self._last_scan.copy()

    # -- gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._begin_episode(seed, options)
        return self._observe(), self._info("none", False)

    def _begin_episode(self, seed: int | None, options: dict[str, Any] | None) -> None:
        """Everything of ``reset`` but the observation and the info: seed, room, start pose,
        backend (the vector env observes the robots it resets in one batch)."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; known: {list(RESET_OPTIONS)}")
        if "world" in options and "room_seed" in options:
            raise ValueError("pass either options['world'] or options['room_seed'], not both")

        self._load_episode(*self._draw_episode(options))

    def _load_episode(self, world: World, room_seed: int, pose: FloatArray) -> None:
        """Start the episode in ``world`` (drawn from ``room_seed``, -1 for a given world) at
        ``pose``: its configuration space, the backend's scene, the counters."""
        self._world, self._room_seed, self._pose = world, room_seed, pose
        self._space = configuration_space(world, self.task)
        self.backend.load(self._scene(world), self._space.primitives)
        self._targets_proposed = 0
        self._episode_over = False
        self._last_path = None

    def _draw_episode(self, options: dict[str, Any]) -> tuple[World, int, FloatArray]:
        """The episode's world, its room seed (-1 for a given world) and the start pose."""
        for attempt in range(ROOM_ATTEMPTS):
            world, room_seed = self._next_world(options)
            try:
                if options.get("robot_pose") is not None:
                    pose = check_pose(world, self.task, options["robot_pose"])
                else:
                    pose = sample_start_pose(world, self.task, self.np_random)
                return world, room_seed, pose
            except WorldGenerationError:
                if "world" in options or "room_seed" in options or attempt == ROOM_ATTEMPTS - 1:
                    raise
        raise AssertionError("unreachable")

    def _next_world(self, options: dict[str, Any]) -> tuple[World, int]:
        if "world" in options:
            world = options["world"]
            if not isinstance(world, World):
                raise TypeError(f"options['world'] must be a World, got {type(world).__name__}")
            extent = math.hypot(*world.size)
            if self.goal_in_observation and extent > self.room.max_extent:
                raise ValueError(
                    f"options['world'] is {extent:.2f} m across, more than this env's goal "
                    f"observation allows ({self.room.max_extent:.2f} m)"
                )
            return world, -1
        room_seed = options.get("room_seed")
        if room_seed is None:
            room_seed = self._draw_room_seed()
        elif isinstance(room_seed, bool) or not isinstance(room_seed, (int, np.integer)):
            raise TypeError(f"options['room_seed'] must be an int, got {room_seed!r}")
        elif room_seed < 0:
            raise ValueError(f"options['room_seed'] must be non-negative, got {room_seed}")
        return self.room_of(int(room_seed)), int(room_seed)

    def _draw_room_seed(self) -> int:
        """The next episode's room seed, from ``np_random``."""
        return int(self.np_random.integers(0, 2**63 - 1))

    def room_of(self, room_seed: int) -> World:
        """The room that ``room_seed`` gives (``reset(options={"room_seed": ...})``'s room)."""
        return self.room.generate(np.random.default_rng(room_seed))

    def step(self, action):
        if self._world is None or self._space is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self._episode_over:
            raise gym.error.ResetNeeded("the episode has ended: call reset() before step()")
        (tx, ty), clipped = self._check_action(action)
        event = self._move(tx, ty)
        terminated = event != "none"
        truncated = not terminated and self._targets_proposed >= self.task.max_targets
        self._episode_over = terminated or truncated
        return (
            self._observe(),
            self.task.reward(event),
            terminated,
            truncated,
            self._info(event, clipped),
        )

    def _move(self, tx: float, ty: float) -> Event:
        """Move along the straight path to the target ``(tx, ty)`` (metres, robot frame);
        the event that ended it. The compiled vector step mirrors this arithmetic."""
        x, y, yaw = self._pose
        cos, sin = math.cos(yaw), math.sin(yaw)
        start = np.array([x, y])
        end = np.array([x + cos * tx - sin * ty, y + sin * tx + cos * ty])
        outcome = resolve_path(self.backend, self._space, start, end, float(self._pose[2]))
        self._pose = np.array([outcome.stop[0], outcome.stop[1], outcome.heading])
        self._targets_proposed += 1
        self._last_path = PathSketch(start, end, outcome.event)
        return outcome.event

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        world = self.world
        points = None
        if self._last_scan is not None:
            valid = self._last_scan > 0
            local = self.lidar.beam_directions[valid] * self._last_scan[valid, None]
            points = to_world_frame(self._pose, local + self._mount)
        return render_top_down(world, self._pose, self.task.robot_radius, points, self._last_path)

    def close(self) -> None:
        self.backend.close()
        super().close()

    # -- helpers --------------------------------------------------------------------------------
    def _scene(self, world: World):
        """What the lidar sees: every obstacle, or all but the target (``target_in_scan``)."""
        if self.target_in_scan:
            return world.obstacles
        others = [i for i in range(len(world.obstacles)) if i != world.target]
        return world.obstacles.subset(others)

    def _check_action(self, action) -> tuple[tuple[float, float], bool]:
        raw = np.asarray(action)
        if raw.dtype.kind not in "iuf":
            raise ValueError(
                f"action must be numeric (a float array of shape (2,)), got dtype {raw.dtype}"
            )
        if raw.shape != (2,):
            raise ValueError(
                f"action must have shape (2,): a target (x forward, y left) in metres in the "
                f"robot frame; got shape {raw.shape}"
            )
        tx, ty = float(raw[0]), float(raw[1])
        if not (math.isfinite(tx) and math.isfinite(ty)):
            raise ValueError(f"action must be finite, got {[tx, ty]}")
        limit = self.task.action_limit
        cx, cy = min(max(tx, -limit), limit), min(max(ty, -limit), limit)
        return (cx, cy), (cx != tx or cy != ty)

    def _observe(self):
        scan = self.lidar.measure(self._distances(), self.np_random)
        self._last_scan = scan
        if not self.goal_in_observation:
            return scan
        return {"goal": self._target_relative().astype(np.float32), "scan": scan}

    def _sensor_origin(self) -> FloatArray:
        """Where the lidar is (world frame, metres)."""
        return self._pose[:2] + rotate(self._mount, self._pose[2])

    def _distances(self) -> FloatArray:
        """True hit distances of the scan from the current pose (metres, ``inf`` = none)."""
        return self.backend.cast_scan(self._sensor_origin(), float(self._pose[2]), self.lidar)

    def _target_relative(self) -> FloatArray:
        """The target's centre in the robot frame (metres)."""
        x, y, yaw = self._pose
        tx, ty = self.world.target_position
        cos, sin = math.cos(yaw), math.sin(yaw)
        dx, dy = tx - x, ty - y
        return np.array([cos * dx + sin * dy, -sin * dx + cos * dy])

    def _info(self, event: Event, action_clipped: bool) -> dict[str, Any]:
        world = self.world
        target = world.target_position
        gap = target_gap(world, self._pose[:2], self.task.robot_radius)
        return {
            "event": EVENTS.index(event) if self.numeric_info else event,
            "is_success": event == "reached",
            "action_clipped": action_clipped,
            "robot_pose": self._pose.copy(),
            "target_position": target,
            "target_relative": self._target_relative(),
            "target_gap": float(gap),
            "targets_proposed": self._targets_proposed,
            "room_seed": self._room_seed,
        }

    # -- pickling: backends drop simulator handles; the world description rebuilds them -------
    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if self._world is not None and self._space is not None:
            self.backend.load(self._world.obstacles, self._space.primitives)
