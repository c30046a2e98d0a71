"""The world description: the one copy of a room that every backend and the renderer read."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from lidar_nav_envs.geometry import FloatArray, Primitives


class WorldGenerationError(RuntimeError):
    """A room generator could not place what its configuration asked for."""


@dataclass(frozen=True, eq=False)
class World:
    """A room as plain 2D geometry in the world frame (metres).

    Attributes:
        obstacles: every solid obstacle: walls, inner walls and poles (boxes and circles).
        target: primitive index (into ``obstacles``) of the target pole.
        bounds: ``(x_min, y_min, x_max, y_max)`` of the free interior the robot is placed in.
        is_wall: one flag per primitive: ``True`` for walls, ``False`` for poles (rendering and
            statistics only; every obstacle blocks rays and robots alike).
        free_space_connected: ``True`` where the generator guarantees that every free position
            reaches every other (so start placement can skip a reachability search).
    """

    obstacles: Primitives
    target: int
    bounds: tuple[float, float, float, float]
    is_wall: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    free_space_connected: bool = False

    def __post_init__(self) -> None:
        n = len(self.obstacles)
        if not 0 <= self.target < n:
            raise ValueError(f"target must index one of the {n} obstacles, got {self.target}")
        x_min, y_min, x_max, y_max = (float(v) for v in self.bounds)
        if not (x_min < x_max and y_min < y_max):
            raise ValueError(f"bounds must be (x_min, y_min, x_max, y_max), got {self.bounds}")
        object.__setattr__(self, "bounds", (x_min, y_min, x_max, y_max))
        is_wall = np.array(self.is_wall, dtype=bool)
        if is_wall.size == 0:
            is_wall = np.zeros(n, dtype=bool)
        if is_wall.shape != (n,):
            raise ValueError(f"is_wall must have one flag per obstacle ({n}), got {is_wall.shape}")
        if is_wall[self.target]:
            raise ValueError("the target must be a pole, not a wall")
        is_wall.setflags(write=False)
        object.__setattr__(self, "is_wall", is_wall)

    @property
    def target_position(self) -> FloatArray:
        """Centre ``(x, y)`` of the target pole (world frame, metres)."""
        return self.obstacles.centre(self.target)

    @property
    def size(self) -> tuple[float, float]:
        """Width and depth of the free interior (metres)."""
        x_min, y_min, x_max, y_max = self.bounds
        return x_max - x_min, y_max - y_min

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, World):
            return NotImplemented
        return (
            self.obstacles == other.obstacles
            and self.target == other.target
            and self.bounds == other.bounds
            and np.array_equal(self.is_wall, other.is_wall)
            and self.free_space_connected == other.free_space_connected
        )

    __hash__ = None  # type: ignore[assignment]


def rectangular_walls(bounds: ArrayLike, thickness: float) -> FloatArray:
    """Four wall boxes enclosing ``bounds`` ``(x_min, y_min, x_max, y_max)`` from outside,
    overlapping at the corners: ``(4, 5)``; for an array of bounds ``(..., 4)``, ``(..., 4, 5)``."""
    x_min, y_min, x_max, y_max = np.moveaxis(np.asarray(bounds, dtype=np.float64), -1, 0)
    cx, cy = (x_min + x_max) / 2, (y_min + y_max) / 2
    half_w = (x_max - x_min) / 2 + thickness
    half_h = (y_max - y_min) / 2 + thickness
    t = thickness / 2
    walls = np.empty((*np.shape(cx), 4, 5))
    walls[..., :2, 0], walls[..., 2:, 1] = cx[..., None], cy[..., None]
    walls[..., 0, 1], walls[..., 1, 1] = y_min - t, y_max + t
    walls[..., 2, 0], walls[..., 3, 0] = x_min - t, x_max + t
    walls[..., :2, 2], walls[..., 2:, 2] = half_w[..., None], half_h[..., None]
    walls[..., 3], walls[..., :2, 4], walls[..., 2:, 4] = t, 0.0, np.pi / 2
    return walls


def make_world(
    *,
    walls: ArrayLike,
    boxes: ArrayLike = (),
    circles: ArrayLike = (),
    target: int,
    bounds: tuple[float, float, float, float],
    free_space_connected: bool = False,
) -> World:
    """Build a :class:`World` from wall boxes, box poles and circle poles.

    The primitive order is: wall boxes, box poles, circle poles. ``target`` indexes the poles
    only (``0`` is the first box pole, or the first circle where there are no box poles).
    """
    walls = np.asarray(walls, dtype=np.float64).reshape(-1, 5)
    pole_boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    pole_circles = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
    num_poles = len(pole_boxes) + len(pole_circles)
    if not 0 <= target < num_poles:
        raise ValueError(f"target must index one of the {num_poles} poles, got {target}")
    obstacles = Primitives(np.concatenate([walls, pole_boxes]), pole_circles)
    is_wall = np.zeros(len(obstacles), dtype=bool)
    is_wall[: len(walls)] = True
    return World(
        obstacles=obstacles,
        target=len(walls) + target,
        bounds=bounds,
        is_wall=is_wall,
        free_space_connected=free_space_connected,
    )
