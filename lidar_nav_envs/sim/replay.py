"""The replay backend: real recorded scans instead of ray casts, a map for collisions.

Observation: the recorded scan whose sensor pose is *nearest* to the robot's sensor pose
(distance ``|dxy| + heading_weight * |dyaw|``, metres) is re-projected into the robot's actual
pose: its end points (world frame, from the recorded pose) are expressed in the robot's sensor
frame and binned into the sensor's beams (nearest beam by bearing; the closest point wins; beams
without a point have no return, and so have points more than half a beam step outside the first
or the last beam of a fan). Scans are therefore
real measurements, only moved; at a recorded pose the observation is that recording. The
virtual target pole, absent from the recordings, is then drawn in: beams that would hit it
are shortened to it (exact ray casts against the pole's circle).

Straight paths: the map's clearance (distance from each cell centre to the nearest blocked,
i.e. occupied or never observed, cell) is sampled every quarter cell along the robot centre's
path; the first sample with less clearance than the robot radius is the collision (precision:
about one map cell). The pole's reach zone is checked exactly in configuration space, and the
nearer event wins.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from lidar_nav_envs.geometry import NO_HIT, FloatArray, Primitives, ray_cast, rotate
from lidar_nav_envs.occupancy_map import OccupancyMap
from lidar_nav_envs.sensor import LidarConfig
from lidar_nav_envs.sim.base import segment_direction


def _beam_of_bearing(bearing: FloatArray, lidar: LidarConfig) -> tuple[np.ndarray, np.ndarray]:
    """The nearest beam of each bearing (radians, robot frame) and whether it is in the fan.

    A fan of less than a full circle is measured from its centre, so that both edge beams
    (-90 and +90 degrees of a 181-beam fan) catch the bearings up to half a step outside them,
    and the bearings behind the fan fall outside it. A full circle wraps around.
    """
    if lidar.num_beams < 2:
        raise ValueError(f"the replay needs a lidar of at least 2 beams, got {lidar.num_beams}")
    step = lidar.angle_increment
    first = lidar.angle_min + math.radians(lidar.mount_yaw_deg)
    if lidar.full_circle:
        offset = np.mod(bearing - first, 2 * math.pi)
        beam = np.rint(offset / step).astype(np.int64) % lidar.num_beams
        return beam, np.ones(len(beam), dtype=bool)
    half_span = step * (lidar.num_beams - 1) / 2
    from_centre = (bearing - (first + half_span) + math.pi) % (2 * math.pi) - math.pi
    beam = np.rint((from_centre + half_span) / step).astype(np.int64)
    return beam, (beam >= 0) & (beam < lidar.num_beams)


class ReplayBackend:
    """Recorded scans and a map behind the :class:`~lidar_nav_envs.sim.LidarBackend` protocol.

    Args:
        ranges: recorded scans ``(N, B)`` in metres (0 = no return).
        angles: their beam angles ``(B,)`` in the sensor frame (radians).
        poses: the recorded sensor poses ``(N, 3)`` in the map's world frame.
        occupancy: the map (see :func:`lidar_nav_envs.occupancy_map.build_map`), or a function
            without arguments that returns it, called on first use (building a map takes
            seconds; a cached one loads in a fraction of that).
        robot_radius: for the path check against the map (metres).
        heading_weight: metres per radian in the nearest-pose distance.
    """

    name = "replay"

    def __init__(
        self,
        ranges: np.ndarray,
        angles: np.ndarray,
        poses: np.ndarray,
        occupancy: OccupancyMap | Callable[[], OccupancyMap],
        *,
        robot_radius: float,
        heading_weight: float = 0.5,
    ) -> None:
        self.poses = np.asarray(poses, dtype=np.float64)
        ranges = np.asarray(ranges, dtype=np.float64)
        valid = ranges > 0
        world = self.poses[:, 2:3] + angles[None, :]
        # Recorded end points in the world frame (NaN where a beam had no return).
        self.end_points = np.stack(
            [
                np.where(valid, self.poses[:, 0:1] + ranges * np.cos(world), np.nan),
                np.where(valid, self.poses[:, 1:2] + ranges * np.sin(world), np.nan),
            ],
            axis=-1,
        )
        self._occupancy = occupancy
        self._factory = None if isinstance(occupancy, OccupancyMap) else occupancy
        self.robot_radius = float(robot_radius)
        self.heading_weight = float(heading_weight)
        self.map_piece = 1  # the index cast_path reports for map collisions
        self.last_index = -1
        self.last_offset = math.inf
        self._scene: Primitives | None = None
        self._space: Primitives | None = None

    @property
    def occupancy(self) -> OccupancyMap:
        """The map (built or read on first use)."""
        if not isinstance(self._occupancy, OccupancyMap):
            self._occupancy = self._occupancy()
        return self._occupancy

    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        if self._factory is not None:  # pickle the recipe, not the map
            state["_occupancy"] = self._factory
        return state

    def load(self, scene: Primitives, configuration_space: Primitives) -> None:
        self._scene = scene
        self._space = configuration_space
        self.map_piece = len(configuration_space)

    def nearest(self, x: float, y: float, yaw: float) -> tuple[int, float]:
        """Index of the nearest recorded pose and its distance (metres + weighted radians)."""
        turn = np.abs((self.poses[:, 2] - yaw + math.pi) % (2 * math.pi) - math.pi)
        distance = np.hypot(self.poses[:, 0] - x, self.poses[:, 1] - y)
        distance += self.heading_weight * turn
        index = int(np.argmin(distance))
        return index, float(distance[index])

    def _loaded(self) -> tuple[Primitives, Primitives]:
        if self._scene is None or self._space is None:
            raise RuntimeError("the backend has no episode loaded: call env.reset() first")
        return self._scene, self._space

    def cast_scan(self, origin: FloatArray, yaw: float, lidar: LidarConfig) -> FloatArray:
        scene, _ = self._loaded()
        self.last_index, self.last_offset = self.nearest(float(origin[0]), float(origin[1]), yaw)
        points = self.end_points[self.last_index]
        points = points[~np.isnan(points[:, 0])]
        local = rotate(points - np.asarray(origin, dtype=np.float64), -yaw)
        distance = np.hypot(local[:, 0], local[:, 1])
        bearing = np.arctan2(local[:, 1], local[:, 0])
        beam, inside = _beam_of_bearing(bearing, lidar)
        distances = np.full(lidar.num_beams, np.inf)
        np.minimum.at(distances, beam[inside], distance[inside])
        pole, _ = ray_cast(origin, rotate(lidar.beam_directions, yaw), scene, lidar.max_range)
        distances = np.minimum(distances, pole)
        distances[distances > lidar.max_range] = np.inf
        return distances

    def cast_path(self, start: FloatArray, end: FloatArray) -> tuple[float, int]:
        _, space = self._loaded()
        direction, length = segment_direction(start, end)
        pole_distance, pole_piece = ray_cast(start, direction[None, :], space, length)
        step = self.occupancy.resolution / 4
        samples = np.arange(0.0, length + step, step)
        samples[-1] = min(samples[-1], length)
        points = np.asarray(start)[None, :] + samples[:, None] * direction[None, :]
        blocked = np.flatnonzero(self.occupancy.clearance_at(points) < self.robot_radius)
        map_distance = float(samples[blocked[0]]) if len(blocked) else math.inf
        if pole_piece[0] != NO_HIT and pole_distance[0] <= map_distance:
            return float(pole_distance[0]), int(pole_piece[0])
        if math.isfinite(map_distance):
            return map_distance, self.map_piece
        return math.inf, NO_HIT

    def close(self) -> None:
        self._scene = None
        self._space = None
