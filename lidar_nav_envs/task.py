"""The navigation task: relative targets, the straight-path outcome, rewards and start poses.

The task is the paper's: the agent proposes a target position relative to the robot; the robot
moves along the straight segment to it. Along that segment the robot's disc is checked, in path
order, against the target pole (reached when the gap between the disc and the pole's surface
drops to ``reach_distance``) and against every other obstacle (collision when the disc touches
it). The first event decides; the robot stops where it happened.

The check is one ray cast in configuration space (see :func:`configuration_space`), so it runs
in whichever lidar backend the env uses; this module never knows which one that is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from lidar_nav_envs._optional import compiled_kernels
from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.geometry import (
    NO_HIT,
    FloatArray,
    Grid,
    IntArray,
    Primitives,
    clearance,
    connected_cells,
    inflate,
    signed_distance_to,
    signed_distances,
    within_distance,
)
from lidar_nav_envs.seeds import uniform
from lidar_nav_envs.sim.base import LidarBackend, segment_direction
from lidar_nav_envs.worlds.world import World, WorldGenerationError

Event = Literal["none", "reached", "collision"]
EVENTS: tuple[Event, ...] = ("none", "reached", "collision")
"""The events in the order of their codes (``info["event"]`` with ``numeric_info=True``)."""


def event_name(event: str | int) -> str:
    """The name of an info's ``event``: a name is returned as it is, a code (an integer, its
    index in :data:`EVENTS`, as envs made with ``numeric_info=True`` give it) as its name."""
    return event if isinstance(event, str) else EVENTS[int(event)]


@dataclass(frozen=True)
class TaskConfig:
    """The navigation task. Lengths in metres.

    Attributes:
        robot_radius: radius of the disc robot (a small indoor robot by default).
        reach_distance: the pole counts as reached when the gap between the robot's disc and
            the pole's surface is at most this along the path (the paper: 0.1 m).
        action_limit: each coordinate of the relative target is limited to
            ``[-action_limit, action_limit]`` (the paper: 2 m).
        max_targets: the episode is truncated after this many proposed targets.
        reach_reward: reward for reaching the pole (ends the episode).
        collision_reward: reward for a collision (ends the episode).
        step_reward: reward for every other step.
        start_clearance: minimum gap between the robot's disc and any obstacle at reset.
        min_start_distance: minimum gap between the robot's disc and the target pole at reset.
        max_start_attempts: candidate start positions tried before giving up on a room.
    """

    robot_radius: float = 0.18
    reach_distance: float = 0.1
    action_limit: float = 2.0
    max_targets: int = 20
    reach_reward: float = 1.0
    collision_reward: float = -1.0
    step_reward: float = 0.0
    start_clearance: float = 0.05
    min_start_distance: float = 1.0
    max_start_attempts: int = 2000

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_number(name, "robot_radius", self.robot_radius, low=0.01, high=2.0)
        check_number(
            name, "reach_distance", self.reach_distance, low=0.0, high=5.0, low_inclusive=False
        )
        check_number(
            name, "action_limit", self.action_limit, low=0.0, high=100.0, low_inclusive=False
        )
        check_integer(name, "max_targets", self.max_targets, low=1, high=10**9)
        for reward in ("reach_reward", "collision_reward", "step_reward"):
            check_number(name, reward, getattr(self, reward), low=-1e6, high=1e6)
        check_number(name, "start_clearance", self.start_clearance, low=0.0, high=10.0)
        check_number(name, "min_start_distance", self.min_start_distance, low=0.0, high=100.0)
        check_integer(name, "max_start_attempts", self.max_start_attempts, low=1, high=10**7)

    @property
    def event_rewards(self) -> tuple[float, float, float]:
        """The reward of each event, in the order of :data:`EVENTS`."""
        return (float(self.step_reward), float(self.reach_reward), float(self.collision_reward))

    def reward(self, event: Event) -> float:
        """The reward of a step that ended with ``event``."""
        return self.event_rewards[EVENTS.index(event)]


@dataclass(frozen=True, eq=False)
class ConfigurationSpace:
    """A world's obstacles inflated for a disc robot: where the robot's *centre* cannot go.

    Attributes:
        primitives: every obstacle grown by the robot radius; the target grown by the robot
            radius plus the reach distance.
        is_target: one flag per piece of ``primitives``: ``True`` for pieces of the target.
    """

    primitives: Primitives
    is_target: np.ndarray


def inflation_margins(count: int, target: int, task: TaskConfig) -> FloatArray:
    """How far each of ``count`` obstacles grows in the configuration space (metres): the
    robot radius, and for the obstacle ``target`` the reach distance besides."""
    margins = np.full(count, task.robot_radius)
    margins[target] += task.reach_distance
    return margins


def configuration_space(world: World, task: TaskConfig) -> ConfigurationSpace:
    """Inflate ``world`` for ``task``'s robot (see :func:`lidar_nav_envs.geometry.inflate`)."""
    margins = inflation_margins(len(world.obstacles), world.target, task)
    inflated = inflate(world.obstacles, margins)
    is_target = inflated.source == world.target
    is_target.setflags(write=False)
    return ConfigurationSpace(primitives=inflated.primitives, is_target=is_target)


@dataclass(frozen=True)
class PathOutcome:
    """What happened on one straight path.

    Attributes:
        event: ``"reached"``, ``"collision"`` or ``"none"``.
        distance: metres travelled from the start until the event (the whole length if none).
        stop: where the robot's centre stopped (world frame).
        heading: the robot's yaw afterwards: the direction of travel (unchanged for an empty
            path).
    """

    event: Event
    distance: float
    stop: FloatArray
    heading: float


def resolve_path(
    backend: LidarBackend,
    space: ConfigurationSpace,
    start: FloatArray,
    end: FloatArray,
    yaw: float,
) -> PathOutcome:
    """Move from ``start`` towards ``end`` (world frame) and report the first event."""
    direction, length = segment_direction(start, end)
    distance, piece = backend.cast_path(start, end)
    heading = math.atan2(direction[1], direction[0]) if length > 0.0 else yaw
    if piece == NO_HIT:
        return PathOutcome("none", length, np.array(end, dtype=np.float64), heading)
    # A piece beyond the configuration space's own is an obstacle the backend knows by itself
    # (the replay backend's map).
    event: Event = (
        "reached" if piece < len(space.is_target) and space.is_target[piece] else ("collision")
    )
    return PathOutcome(event, distance, start + direction * distance, heading)


def target_clearance(world: World, points: FloatArray, robot_radius: float) -> FloatArray:
    """Gap (metres) between a robot disc at each point ``(P, 2)`` and the target's surface."""
    return signed_distances(points, world.obstacles.subset([world.target]))[:, 0] - robot_radius


def target_gap(world: World, position: FloatArray, robot_radius: float) -> float:
    """Gap (metres) between a robot disc at one position and the target's surface."""
    return signed_distance_to(position, world.obstacles, world.target) - robot_radius


REACHABILITY_CELL = 0.1
"""Grid cell size (metres) of the reachability search used where free space may be split."""


def _reachable_cells(world: World, task: TaskConfig) -> tuple[Grid, IntArray]:
    """The cells (row-major flat indices into the grid) from whose centres a collision-free
    path to the target's reach zone is certified.

    A cell is free when its centre has at least ``robot_radius + cell / 2`` clearance, so the
    straight moves between neighbouring free centres are collision-free; free cells from which
    the target is reached seed a search for the 4-connected free cells joined to them.
    """
    grid = Grid.covering(world.bounds, REACHABILITY_CELL)
    h = grid.cell
    free = ~within_distance(grid, world.obstacles, task.robot_radius + h / 2)
    target_only = world.obstacles.subset([world.target])
    seeds = free & within_distance(
        grid, target_only, task.robot_radius + task.reach_distance + h / 2
    )
    return grid, connected_cells(free, seeds)


START_BATCH = 64
"""Start position candidates drawn (and checked) at a time by :func:`sample_start_pose`."""


def start_area(bounds: ArrayLike, task: TaskConfig) -> tuple[FloatArray, FloatArray]:
    """Where :func:`sample_start_pose` draws the start positions of a room whose free space is
    connected: the interior ``bounds`` ``(x_min, y_min, x_max, y_max)`` (or an array of them,
    ``(..., 4)``) shrunk by the robot radius plus ``start_clearance``; the corners ``(x, y)``
    with the smallest and the largest coordinates, each ``(..., 2)`` (world frame, metres)."""
    bounds = np.asarray(bounds, dtype=np.float64)
    needed = task.robot_radius + task.start_clearance
    return bounds[..., :2] + needed, bounds[..., 2:] - needed


def sample_start_pose(world: World, task: TaskConfig, rng: np.random.Generator) -> FloatArray:
    """A random start pose ``(x, y, yaw)``: collision-free, away from the target, reachable.

    The position is at least ``start_clearance`` from every obstacle and ``min_start_distance``
    from the target pole (gaps to the robot's disc). Where the world does not guarantee connected
    free space, the position also lies in the region certified to reach the target. Raises
    :class:`WorldGenerationError` after ``max_start_attempts`` candidates.
    """
    grid, cells = (None, None) if world.free_space_connected else _reachable_cells(world, task)
    if cells is not None and len(cells) == 0:
        raise WorldGenerationError("no start position in this room can reach the target pole")
    low, high = start_area(world.bounds, task)
    for first in range(0, task.max_start_attempts, START_BATCH):
        count = min(START_BATCH, task.max_start_attempts - first)
        if grid is None or cells is None:
            points = uniform(rng, low, high, (count, 2))
        else:
            chosen = grid.centres_at(cells[rng.integers(len(cells), size=count)])
            # Within a disc of radius cell/2 around a certified centre, so the short move to it
            # is collision-free too.
            points = chosen + rng.uniform(-0.35 * grid.cell, 0.35 * grid.cell, size=(count, 2))
        found = _first_start_candidate(world, task, points)
        if found >= 0:
            x, y = points[found]
            return np.array([x, y, uniform(rng, -math.pi, math.pi)])
    raise WorldGenerationError(
        f"no collision-free start pose at least {task.min_start_distance} m from the target "
        f"found in {task.max_start_attempts} attempts"
    )


def _first_start_candidate(world: World, task: TaskConfig, points: FloatArray) -> int:
    """Index of the first point ``(P, 2)`` that is a valid start position (``start_clearance``
    from every obstacle, ``min_start_distance`` from the target: gaps to the robot's disc), -1
    if none; compiled with numba where installed (the same answer)."""
    r = task.robot_radius
    needed = r + task.start_clearance
    kernels = compiled_kernels()
    if kernels is not None:
        boxes = world.obstacles.boxes
        return int(
            kernels.first_start_candidate(
                points, boxes, np.cos(boxes[:, 4]), np.sin(boxes[:, 4]), world.obstacles.circles,
                world.target, r, needed, task.min_start_distance,
            )
        )  # fmt: skip
    ok = (clearance(points, world.obstacles) >= needed) & (
        target_clearance(world, points, r) >= task.min_start_distance
    )
    return int(np.argmax(ok)) if ok.any() else -1


def check_pose(world: World, task: TaskConfig, pose: FloatArray) -> FloatArray:
    """Validate a user-given start pose; raise ``ValueError`` naming what is wrong."""
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"robot_pose must be three finite numbers (x, y, yaw), got {pose!r}")
    gap = clearance(pose[:2], world.obstacles)[0] - task.robot_radius
    if gap < 0:
        raise ValueError(f"robot_pose {pose[:2].tolist()} overlaps an obstacle by {-gap:.3f} m")
    reach_gap = target_gap(world, pose[:2], task.robot_radius)
    if reach_gap <= task.reach_distance:
        raise ValueError(
            f"robot_pose {pose[:2].tolist()} already reaches the target pole "
            f"(gap {reach_gap:.3f} m)"
        )
    return pose
