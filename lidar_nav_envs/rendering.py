"""Top-down RGB pictures of a world, the robot, its scan and its last path (pure numpy)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidar_nav_envs.geometry import FloatArray
from lidar_nav_envs.worlds.world import World

BACKGROUND = (228, 228, 228)
FLOOR = (255, 255, 255)
WALL = (60, 60, 60)
POLE = (140, 140, 140)
TARGET = (255, 140, 0)
ROBOT = (40, 90, 200)
HEADING = (255, 255, 255)
SCAN = (0, 170, 80)
PATH_COLOURS = {"none": (40, 90, 200), "reached": (0, 170, 80), "collision": (220, 30, 30)}


@dataclass(frozen=True)
class PathSketch:
    """The last proposed path: start and end (world frame) and its event."""

    start: FloatArray
    end: FloatArray
    event: str


class Canvas:
    """An RGB image over a world-frame rectangle, with +y drawn upwards."""

    def __init__(self, extent: tuple[float, float, float, float], max_pixels: int) -> None:
        x_min, y_min, x_max, y_max = extent
        self.scale = max_pixels / max(x_max - x_min, y_max - y_min)  # pixels per metre
        self.width = max(1, round((x_max - x_min) * self.scale))
        self.height = max(1, round((y_max - y_min) * self.scale))
        self.x_min, self.y_max = x_min, y_max
        self.image = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self.image[:] = BACKGROUND

    def to_pixels(self, points: FloatArray) -> tuple[np.ndarray, np.ndarray]:
        """Column and row (float) of world points ``(..., 2)``."""
        return (points[..., 0] - self.x_min) * self.scale, (
            self.y_max - points[..., 1]
        ) * self.scale

    def _window(self, centre: FloatArray, reach: float):
        col, row = self.to_pixels(np.asarray(centre, dtype=np.float64))
        r = reach * self.scale + 1
        c0, c1 = max(int(col - r), 0), min(int(col + r) + 2, self.width)
        r0, r1 = max(int(row - r), 0), min(int(row + r) + 2, self.height)
        if c0 >= c1 or r0 >= r1:
            return None
        cols, rows = np.meshgrid(np.arange(c0, c1) + 0.5, np.arange(r0, r1) + 0.5)
        world_x = self.x_min + cols / self.scale
        world_y = self.y_max - rows / self.scale
        return (slice(r0, r1), slice(c0, c1)), world_x, world_y

    def fill_box(self, box: FloatArray, colour) -> None:
        cx, cy, hx, hy, yaw = box
        window = self._window((cx, cy), float(np.hypot(hx, hy)))
        if window is None:
            return
        where, x, y = window
        cos, sin = np.cos(yaw), np.sin(yaw)
        lx = (x - cx) * cos + (y - cy) * sin
        ly = -(x - cx) * sin + (y - cy) * cos
        mask = (np.abs(lx) <= hx) & (np.abs(ly) <= hy)
        self.image[where][mask] = colour

    def fill_disc(self, centre: FloatArray, radius: float, colour) -> None:
        window = self._window(centre, radius)
        if window is None:
            return
        where, x, y = window
        mask = (x - centre[0]) ** 2 + (y - centre[1]) ** 2 <= max(radius, 0.5 / self.scale) ** 2
        self.image[where][mask] = colour

    def draw_line(self, start: FloatArray, end: FloatArray, colour, width_px: int = 2) -> None:
        length_px = float(np.hypot(*(np.asarray(end) - np.asarray(start)))) * self.scale
        steps = max(2, int(length_px * 2))
        t = np.linspace(0.0, 1.0, steps)[:, None]
        points = np.asarray(start) * (1 - t) + np.asarray(end) * t
        self.plot_points(points, colour, size_px=width_px)

    def plot_points(self, points: FloatArray, colour, size_px: int = 2) -> None:
        if len(points) == 0:
            return
        col, row = self.to_pixels(np.asarray(points, dtype=np.float64))
        col, row = col.astype(np.int64), row.astype(np.int64)
        for dc in range(size_px):
            for dr in range(size_px):
                c, r = col + dc - size_px // 2, row + dr - size_px // 2
                ok = (c >= 0) & (c < self.width) & (r >= 0) & (r < self.height)
                self.image[r[ok], c[ok]] = colour


def render_top_down(
    world: World,
    robot_pose: FloatArray,
    robot_radius: float,
    scan_points: FloatArray | None = None,
    path: PathSketch | None = None,
    max_pixels: int = 480,
) -> np.ndarray:
    """A ``(H, W, 3)`` uint8 picture: walls, poles, target, robot, lidar endpoints, last path.

    Args:
        world: the room.
        robot_pose: ``(x, y, yaw)`` in the world frame.
        robot_radius: the robot disc's radius (metres).
        scan_points: world-frame end points of the valid lidar beams ``(P, 2)``.
        path: the last proposed path, drawn in green (reached), red (collision) or blue.
        max_pixels: length of the image's longer side.
    """
    obstacles = world.obstacles
    margin = float(np.max(obstacles.boxes[:, 3], initial=0.0)) * 2 + 0.3
    x_min, y_min, x_max, y_max = world.bounds
    canvas = Canvas((x_min - margin, y_min - margin, x_max + margin, y_max + margin), max_pixels)
    canvas.fill_box(
        np.array(
            [
                (x_min + x_max) / 2,
                (y_min + y_max) / 2,
                (x_max - x_min) / 2,
                (y_max - y_min) / 2,
                0.0,
            ]
        ),
        FLOOR,
    )
    for index in range(len(obstacles)):
        colour = TARGET if index == world.target else WALL if world.is_wall[index] else POLE
        if index < obstacles.num_boxes:
            canvas.fill_box(obstacles.boxes[index], colour)
        else:
            x, y, radius = obstacles.circles[index - obstacles.num_boxes]
            canvas.fill_disc(np.array([x, y]), radius, colour)
    if path is not None:
        canvas.draw_line(path.start, path.end, PATH_COLOURS.get(path.event, ROBOT))
    if scan_points is not None:
        canvas.plot_points(scan_points, SCAN, size_px=2)
    x, y, yaw = robot_pose
    canvas.fill_disc(np.array([x, y]), robot_radius, ROBOT)
    tip = np.array([x + robot_radius * np.cos(yaw), y + robot_radius * np.sin(yaw)])
    canvas.draw_line(np.array([x, y]), tip, HEADING)
    return canvas.image


MAP_FREE = (255, 255, 255)
MAP_BLOCKED = (200, 200, 200)
MAP_OCCUPIED = (60, 60, 60)


def render_replay(
    occupancy,
    world: World,
    robot_pose: FloatArray,
    robot_radius: float,
    scan_points: FloatArray | None = None,
    path: PathSketch | None = None,
    window: float = 12.0,
    max_pixels: int = 480,
) -> np.ndarray:
    """A ``(H, W, 3)`` picture of the map around the robot (``window`` metres across): free,
    blocked and occupied cells, the target pole, the robot, its scan and last path."""
    x, y, yaw = robot_pose
    half = window / 2
    canvas = Canvas((x - half, y - half, x + half, y + half), max_pixels)
    rows, cols = np.meshgrid(
        np.arange(canvas.height) + 0.5, np.arange(canvas.width) + 0.5, indexing="ij"
    )
    points = np.stack(
        [canvas.x_min + cols / canvas.scale, canvas.y_max - rows / canvas.scale], axis=-1
    )
    i, j, inside = occupancy.cells(points)
    colour = np.empty((*inside.shape, 3), dtype=np.uint8)
    colour[:] = MAP_BLOCKED
    colour[inside & occupancy.free[i, j]] = MAP_FREE
    colour[inside & occupancy.occupied[i, j]] = MAP_OCCUPIED
    canvas.image[:] = colour
    px, py, radius = world.obstacles.circles[0]
    canvas.fill_disc(np.array([px, py]), radius, TARGET)
    if path is not None:
        canvas.draw_line(path.start, path.end, PATH_COLOURS.get(path.event, ROBOT))
    if scan_points is not None:
        canvas.plot_points(scan_points, SCAN, size_px=2)
    canvas.fill_disc(np.array([x, y]), robot_radius, ROBOT)
    tip = np.array([x + robot_radius * np.cos(yaw), y + robot_radius * np.sin(yaw)])
    canvas.draw_line(np.array([x, y]), tip, HEADING)
    return canvas.image
