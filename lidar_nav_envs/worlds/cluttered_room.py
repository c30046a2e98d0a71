"""ClutteredRoom: a larger room with inner walls and many round and square poles.

The paper's "main environment": side lengths in [5 m, 10 m], additional walls that hide regions
from the lidar, round and square poles with diameters in [0.1 m, 0.4 m] placed preferably near
each other and in corners, at most 0.25 poles per square metre on average.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidar_nav_envs._validation import check_integer, check_interval, check_number
from lidar_nav_envs.geometry import point_clearance
from lidar_nav_envs.seeds import uniform
from lidar_nav_envs.worlds.world import World, WorldGenerationError, make_world, rectangular_walls


@dataclass(frozen=True)
class ClutteredRoomConfig:
    """How ClutteredRoom rooms are drawn. All lengths in metres.

    Attributes:
        size_range: both interior side lengths are drawn uniformly from this interval.
        wall_thickness: thickness of outer and inner walls.
        inner_wall_count: inclusive range of the number of inner walls. Each inner wall starts at
            a random point of an outer wall (at least ``inner_wall_spacing`` from corners and from
            other inner walls on that side) and reaches perpendicularly into the room.
        inner_wall_length: inclusive range of an inner wall's length as a fraction of the room
            extent it reaches into.
        inner_wall_spacing: minimum distance between an inner wall and a corner or another inner
            wall on the same side.
        pole_diameter_range: pole diameters (round) or side lengths (square) are uniform here.
        pole_density_range: the number of poles is ``round(density * area)`` with the density
            (poles per square metre) drawn uniformly from this range; at least one pole.
        square_pole_fraction: probability that a pole is square (otherwise round).
        corner_probability: probability that a pole is placed in a corner (a room corner or where
            an inner wall meets an outer wall), touching neither wall closer than ``min_gap``.
        cluster_probability: probability that a pole is placed next to an already placed pole.
            Poles that are neither cornered nor clustered are uniform in the interior.
        min_gap: minimum free gap between a pole and any other obstacle.
        max_attempts: placement attempts per pole and per inner wall; a pole that cannot be
            placed within them raises :class:`WorldGenerationError` (never an endless loop).
    """

    size_range: tuple[float, float] = (5.0, 10.0)
    wall_thickness: float = 0.1
    inner_wall_count: tuple[int, int] = (1, 3)
    inner_wall_length: tuple[float, float] = (0.3, 0.6)
    inner_wall_spacing: float = 1.0
    pole_diameter_range: tuple[float, float] = (0.1, 0.4)
    pole_density_range: tuple[float, float] = (0.05, 0.25)
    square_pole_fraction: float = 0.5
    corner_probability: float = 0.3
    cluster_probability: float = 0.4
    min_gap: float = 0.02
    max_attempts: int = 200

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_interval(name, "size_range", self.size_range, low=2.0, high=100.0)
        check_number(name, "wall_thickness", self.wall_thickness, low=0.01, high=1.0)
        if not isinstance(self.inner_wall_count, (tuple, list)) or len(self.inner_wall_count) != 2:
            raise TypeError(
                f"{name}.inner_wall_count must be a pair (min, max) of integers, "
                f"got {self.inner_wall_count!r}"
            )
        lo, hi = self.inner_wall_count
        check_integer(name, "inner_wall_count[0]", lo, low=0, high=20)
        check_integer(name, "inner_wall_count[1]", hi, low=lo, high=20)
        check_interval(name, "inner_wall_length", self.inner_wall_length, low=0.0, high=0.9)
        check_number(name, "inner_wall_spacing", self.inner_wall_spacing, low=0.0, high=50.0)
        check_interval(name, "pole_diameter_range", self.pole_diameter_range, low=0.01, high=2.0)
        check_interval(name, "pole_density_range", self.pole_density_range, low=0.0, high=2.0)
        for field_name in ("square_pole_fraction", "corner_probability", "cluster_probability"):
            check_number(name, field_name, getattr(self, field_name), low=0.0, high=1.0)
        if self.corner_probability + self.cluster_probability > 1.0:
            raise ValueError(
                f"{name}: corner_probability + cluster_probability must be <= 1, got "
                f"{self.corner_probability} + {self.cluster_probability}"
            )
        check_number(name, "min_gap", self.min_gap, low=0.0, high=10.0)
        check_integer(name, "max_attempts", self.max_attempts, low=1, high=1_000_000)

    @property
    def max_extent(self) -> float:
        """Largest possible interior diagonal (metres): a bound on in-room distances."""
        return float(np.hypot(self.size_range[1], self.size_range[1]))

    def generate(self, rng: np.random.Generator) -> World:
        """Draw a room with interior ``[0, w] x [0, h]``; the target is one pole, uniformly."""
        width, depth = (float(v) for v in rng.uniform(*self.size_range, size=2))
        bounds = (0.0, 0.0, width, depth)
        walls = [*rectangular_walls(bounds, self.wall_thickness)]
        corners = [  # (corner point, inward unit diagonal)
            ((0.0, 0.0), (1.0, 1.0)),
            ((width, 0.0), (-1.0, 1.0)),
            ((0.0, depth), (1.0, -1.0)),
            ((width, depth), (-1.0, -1.0)),
        ]
        self._add_inner_walls(rng, width, depth, walls, corners)
        poles_box, poles_circle = self._place_poles(rng, bounds, np.array(walls), corners)
        num_poles = len(poles_box) + len(poles_circle)
        return make_world(
            walls=walls,
            boxes=poles_box,
            circles=poles_circle,
            target=int(rng.integers(num_poles)),
            bounds=bounds,
        )

    def _add_inner_walls(self, rng, width, depth, walls, corners) -> None:
        half_t = self.wall_thickness / 2
        count = int(rng.integers(self.inner_wall_count[0], self.inner_wall_count[1] + 1))
        taken: dict[int, list[float]] = {0: [], 1: [], 2: [], 3: []}
        spacing = self.inner_wall_spacing
        for _ in range(count):
            for _attempt in range(self.max_attempts):
                side = int(rng.integers(4))  # 0 bottom, 1 top, 2 left, 3 right
                along = width if side < 2 else depth
                across = depth if side < 2 else width
                if along <= 2 * spacing:
                    continue
                pos = float(rng.uniform(spacing, along - spacing))
                if all(abs(pos - other) >= spacing for other in taken[side]):
                    break
            else:
                continue  # no free spot on any side: the room gets fewer inner walls
            taken[side].append(pos)
            length = float(rng.uniform(*self.inner_wall_length)) * across
            # The wall reaches from inside the outer wall (half a thickness) to `length`.
            span = length + half_t
            mid = length / 2 - half_t / 2
            if side == 0:
                walls.append([pos, mid, span / 2, half_t, np.pi / 2])
                corners += [((pos - half_t, 0.0), (-1.0, 1.0)), ((pos + half_t, 0.0), (1.0, 1.0))]
            elif side == 1:
                walls.append([pos, depth - mid, span / 2, half_t, np.pi / 2])
                corners += [
                    ((pos - half_t, depth), (-1.0, -1.0)),
                    ((pos + half_t, depth), (1.0, -1.0)),
                ]
            elif side == 2:
                walls.append([mid, pos, span / 2, half_t, 0.0])
                corners += [((0.0, pos - half_t), (1.0, -1.0)), ((0.0, pos + half_t), (1.0, 1.0))]
            else:
                walls.append([width - mid, pos, span / 2, half_t, 0.0])
                corners += [
                    ((width, pos - half_t), (-1.0, -1.0)),
                    ((width, pos + half_t), (-1.0, 1.0)),
                ]

    def _place_poles(self, rng, bounds, walls, corners):
        width, depth = bounds[2], bounds[3]
        density = rng.uniform(*self.pole_density_range)
        num_poles = max(1, round(density * width * depth))
        # Walls and poles so far, in arrays filled as the poles are placed.
        boxes = np.empty((len(walls) + num_poles, 5))
        boxes[: len(walls)] = walls
        circles = np.empty((num_poles, 3))
        num_boxes, num_circles = len(walls), 0
        placed: list[tuple[float, float, float]] = []  # centre and bounding radius
        for k in range(num_poles):
            diameter = uniform(rng, *self.pole_diameter_range)
            square = rng.random() < self.square_pole_fraction
            half = diameter / 2
            bounding = half * _SQRT2 if square else half
            obstacle_boxes, obstacle_circles = boxes[:num_boxes], circles[:num_circles]
            for _attempt in range(self.max_attempts):
                centre = self._propose_centre(rng, bounds, bounding, corners, placed)
                inside = (
                    bounding <= centre[0] <= width - bounding
                    and bounding <= centre[1] <= depth - bounding
                )
                if (
                    inside
                    and point_clearance(centre, obstacle_boxes, obstacle_circles)
                    >= bounding + self.min_gap
                ):
                    break
            else:
                raise WorldGenerationError(
                    f"could not place pole {k + 1} of {num_poles} in a {width:.2f} m x "
                    f"{depth:.2f} m room within {self.max_attempts} attempts; lower "
                    "pole_density_range or pole_diameter_range"
                )
            if square:
                boxes[num_boxes] = centre[0], centre[1], half, half, uniform(rng, 0.0, np.pi / 2)
                num_boxes += 1
            else:
                circles[num_circles] = centre[0], centre[1], half
                num_circles += 1
            placed.append((centre[0], centre[1], bounding))
        return boxes[len(walls) : num_boxes], circles[:num_circles]

    def _propose_centre(self, rng, bounds, bounding, corners, placed) -> tuple[float, float]:
        """A candidate pole centre ``(x, y)`` (metres, room frame): in a corner, beside a placed
        pole or uniform in the interior. Plain floats: this runs once per placement attempt."""
        choice = rng.random()
        if choice < self.corner_probability:
            (px, py), (ix, iy) = corners[int(rng.integers(len(corners)))]
            base = bounding + self.min_gap
            offset_x = base + uniform(rng, 0.0, 0.3)
            offset_y = base + uniform(rng, 0.0, 0.3)
            return px + ix * offset_x, py + iy * offset_y
        if placed and choice < self.corner_probability + self.cluster_probability:
            x, y, other = placed[int(rng.integers(len(placed)))]
            distance = other + bounding + self.min_gap + uniform(rng, 0.0, 0.5)
            angle = uniform(rng, -np.pi, np.pi)
            return x + distance * np.cos(angle), y + distance * np.sin(angle)
        return (
            uniform(rng, bounding, bounds[2] - bounding),
            uniform(rng, bounding, bounds[3] - bounding),
        )


_SQRT2 = math.sqrt(2.0)
"""The bounding radius of a square pole per half side (``np.sqrt(2.0)``, the same double)."""
