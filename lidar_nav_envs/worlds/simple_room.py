"""SimpleRoom: a rectangular room with one round pole (the paper's "simple environment")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidar_nav_envs._validation import check_interval, check_number
from lidar_nav_envs.seeds import uniform
from lidar_nav_envs.worlds.world import World, make_world, rectangular_walls


@dataclass(frozen=True)
class SimpleRoomConfig:
    """How SimpleRoom rooms are drawn. All lengths in metres.

    Attributes:
        size_range: both side lengths of the free interior are drawn uniformly from this
            interval (the paper: 4 m to 8 m).
        pole_diameter: diameter of the single round target pole (the paper: 0.2 m).
        wall_thickness: thickness of the four walls, built outside the interior.
        pole_wall_gap: minimum free gap between the pole's surface and the walls.
    """

    size_range: tuple[float, float] = (4.0, 8.0)
    pole_diameter: float = 0.2
    wall_thickness: float = 0.1
    pole_wall_gap: float = 0.05

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_interval(name, "size_range", self.size_range, low=1.0, high=100.0)
        check_number(name, "pole_diameter", self.pole_diameter, low=0.01, high=2.0)
        check_number(name, "wall_thickness", self.wall_thickness, low=0.01, high=1.0)
        check_number(name, "pole_wall_gap", self.pole_wall_gap, low=0.0, high=10.0)
        free = self.size_range[0] - self.pole_diameter - 2 * self.pole_wall_gap
        if free <= 0:
            raise ValueError(
                f"{name}: the smallest room ({self.size_range[0]} m) leaves no room for the pole "
                f"(diameter {self.pole_diameter} m, gap {self.pole_wall_gap} m to each wall)"
            )

    @property
    def max_extent(self) -> float:
        """Largest possible interior diagonal (metres): a bound on in-room distances."""
        return float(np.hypot(self.size_range[1], self.size_range[1]))

    def generate(self, rng: np.random.Generator) -> World:
        """Draw a room: interior ``[0, w] x [0, h]``, pole uniform in the free interior."""
        return self.build(*self.draw(rng))

    def draw(self, rng: np.random.Generator) -> tuple[float, float, float, float]:
        """The random numbers of a room, as :meth:`generate` draws them: the interior's width
        and depth and the pole centre ``(x, y)`` (world frame, metres)."""
        width, depth = (float(v) for v in uniform(rng, *self.size_range, 2))
        margin = self.pole_diameter / 2 + self.pole_wall_gap
        return (
            width,
            depth,
            uniform(rng, margin, width - margin),
            uniform(rng, margin, depth - margin),
        )

    def build(self, width: float, depth: float, pole_x: float, pole_y: float) -> World:
        """The room of :meth:`draw`'s numbers (metres)."""
        bounds = (0.0, 0.0, width, depth)
        return make_world(
            walls=rectangular_walls(bounds, self.wall_thickness),
            circles=[[pole_x, pole_y, self.pole_diameter / 2]],
            target=0,
            bounds=bounds,
            free_space_connected=True,
        )
