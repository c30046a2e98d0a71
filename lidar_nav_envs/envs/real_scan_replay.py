"""RealScanReplay-v0: the navigation task on real recorded scans (by default MIT Killian Court)."""

from __future__ import annotations

import functools
import hashlib
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np

from lidar_nav_envs._validation import check_interval, check_number
from lidar_nav_envs.envs.lidar_nav_env import LidarNavEnv
from lidar_nav_envs.geometry import FloatArray, Grid, Primitives, connected_to, within_distance
from lidar_nav_envs.io import atomic_write
from lidar_nav_envs.occupancy_map import OccupancyMap, build_map
from lidar_nav_envs.task import TaskConfig
from lidar_nav_envs.worlds.world import World, WorldGenerationError, make_world

if TYPE_CHECKING:
    from lidar_nav_envs.readers import RecordedScans

START_CANDIDATES = 50
POLE_CANDIDATES = 40
REACH_WINDOW = 6.0
"""Half side (metres) of the window around the start in which the pole must be reachable."""


@dataclass(frozen=True)
class ReplayConfig:
    """Which recording is replayed, and how episodes are drawn on it.

    Attributes:
        dataset: the recording to replay, with poses: ``"killian"`` (MIT Killian Court from the
            ``rtb-data`` package); the path of a recording file of any format
            :func:`~lidar_nav_envs.readers.read_scans` reads (g2o, CARMEN log); the path of a
            dataset folder made by ``lidar-nav import-scans``
            (:func:`~lidar_nav_envs.datasets.load_recording`); or a
            :class:`~lidar_nav_envs.readers.RecordedScans` built in Python.
        max_range: ranges beyond this are no return (metres; the paper's images use 10 m).
        map_resolution: cell size of the map built from all scans and poses (metres).
        max_offset: the nearest recorded pose may be at most this far (metres plus
            ``heading_weight`` x radians) from the robot; beyond it the episode is truncated
            (``info["in_coverage"]`` is False).
        heading_weight: metres per radian in that distance.
        pole_diameter: the virtual target pole's diameter (metres).
        pole_distance: the pole is placed this far from the start (metres, centre to centre),
            in free space with at least ``pole_clearance`` to the map's blocked cells, and
            reachable from the start.
        pole_clearance: free space around the pole (metres).
        cache_dir: where built maps are kept (default: ``$XDG_CACHE_HOME/lidar_nav_envs``).
        pose_check: what to do with poses that look like raw odometry (revisits that disagree,
            see :mod:`lidar_nav_envs.readers.poses`; the map would be blurred and doubled):
            ``"raise"`` (default) refuses the recording with a ``ReaderError``, ``"warn"``
            replays it with a ``PoseWarning``. A recording without revisits (a single pass)
            cannot be checked: it is replayed with a ``PoseWarning`` that says so. The bundled
            Killian Court is not checked (its poses are optimised; the test suite checks them).
    """

    dataset: str | RecordedScans = "killian"
    max_range: float = 10.0
    map_resolution: float = 0.1
    max_offset: float = 1.0
    heading_weight: float = 0.5
    pole_diameter: float = 0.2
    pole_distance: tuple[float, float] = (1.5, 5.0)
    pole_clearance: float = 0.3
    cache_dir: str | None = None
    pose_check: Literal["raise", "warn"] = "raise"

    def __post_init__(self) -> None:
        from lidar_nav_envs.readers import RecordedScans

        name = type(self).__name__
        if isinstance(self.dataset, os.PathLike):
            object.__setattr__(self, "dataset", os.fspath(self.dataset))
        if not isinstance(self.dataset, (str, RecordedScans)):
            raise TypeError(
                f"{name}.dataset must be 'killian', a path or a RecordedScans, "
                f"got {type(self.dataset).__name__}"
            )
        if self.pose_check not in ("raise", "warn"):
            raise ValueError(
                f"{name}.pose_check must be 'raise' or 'warn', got {self.pose_check!r}"
            )
        check_number(name, "max_range", self.max_range, low=0.5, high=1000.0)
        check_number(name, "map_resolution", self.map_resolution, low=0.01, high=1.0)
        check_number(name, "max_offset", self.max_offset, low=0.0, high=100.0, low_inclusive=False)
        check_number(name, "heading_weight", self.heading_weight, low=0.0, high=100.0)
        check_number(name, "pole_diameter", self.pole_diameter, low=0.01, high=2.0)
        check_interval(name, "pole_distance", self.pole_distance, low=0.1, high=100.0)
        check_number(name, "pole_clearance", self.pole_clearance, low=0.0, high=10.0)

    @property
    def max_extent(self) -> float:
        """A bound on the target's distance in an episode (for the goal observation)."""
        return 64.0


@lru_cache(maxsize=4)
def _recording(dataset: str | RecordedScans, max_range: float, pose_check: str):
    """The recording of ``dataset`` (see :class:`ReplayConfig`), cut at ``max_range``."""
    from lidar_nav_envs.readers import check_poses, load_killian, read_scans

    if not isinstance(dataset, str):
        recording = dataset
    elif dataset == "killian":
        recording = load_killian()
    elif (Path(dataset) / "manifest.json").is_file():
        from lidar_nav_envs.datasets import load_recording

        recording = load_recording(dataset)
    else:
        recording = read_scans(dataset)
    if recording.poses is None:
        raise ValueError(f"{recording.source} has no poses: the replay env needs them")
    if dataset != "killian":
        check_poses(recording, action=pose_check, what="RealScanReplay-v0")
    return recording.with_max_range(max_range) if max_range < recording.max_range else recording


def _cache_folder(config: ReplayConfig) -> Path:
    if config.cache_dir:
        return Path(config.cache_dir)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lidar_nav_envs"


@lru_cache(maxsize=4)
def _occupancy(config: ReplayConfig) -> OccupancyMap:
    """The map for a config: built once, then read from the cache folder."""
    recording = _recording(config.dataset, config.max_range, config.pose_check)
    digest = hashlib.sha256()
    for array in (recording.ranges, recording.angles, recording.poses):
        digest.update(np.ascontiguousarray(array).tobytes())
    digest.update(f"{config.map_resolution}-{config.max_range}-v1".encode())
    path = _cache_folder(config) / f"map-{digest.hexdigest()[:16]}.npz"
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as data:
                occupancy = OccupancyMap(
                    origin=(float(data["origin"][0]), float(data["origin"][1])),
                    resolution=float(data["resolution"]),
                    occupied=data["occupied"],
                    free=data["free"],
                    clearance=data["clearance"],
                )
            return occupancy
        except (OSError, KeyError, ValueError):
            pass  # a damaged cache entry is rebuilt
    occupancy = build_map(
        recording.ranges,
        recording.angles,
        recording.poses,
        resolution=config.map_resolution,
        max_range=config.max_range,
    )
    try:
        with atomic_write(path) as handle:
            np.savez_compressed(
                handle,
                origin=np.array(occupancy.origin),
                resolution=np.array(occupancy.resolution),
                occupied=occupancy.occupied,
                free=occupancy.free,
                clearance=occupancy.clearance,
            )
    except OSError:
        pass  # no writable cache: the map is rebuilt next time
    return occupancy


class RealScanReplayEnv(LidarNavEnv):
    """## Description
    The paper's navigation task on real 2D-lidar recordings: by default MIT Killian Court
    (3873 scans of a 180 degree laser, 1 degree steps, with globally consistent poses), or
    any recording with poses (``room={"dataset": ...}``: a file, an imported dataset folder
    or a ``RecordedScans``). Each
    step the robot moves along a straight path to the proposed target; it sees the recorded scan
    taken nearest to its pose, re-projected into its actual pose (see
    :mod:`lidar_nav_envs.sim.replay`), with a virtual target pole drawn in. A map built from all
    scans and poses (occupied and never-observed cells are blocked) decides collisions.

    ## Action Space
    As SimpleRoom: ``Box(-2, 2, (2,), float32)``, a target in metres in the robot frame.

    ## Observation Space
    ``Dict(scan=Box(0, 10, (180,), float32), goal=Box(-64, 64, (2,), float32))``: the recorded
    ranges (Killian: 180 beams from -90 to +89 degrees, 0.0 = no return; only the front half
    circle is seen; another recording: its own beams) and the pole's centre in the robot frame;
    ``goal_in_observation=False`` leaves the scan.

    ## Rewards
    As SimpleRoom: +1 for reaching the pole (gap 0.1 m) before any collision with the map, -1
    for a collision, 0 otherwise.

    ## Starting State
    A recorded pose (position and heading) with at least 0.23 m of clearance in the map, so the
    first observation is that pose's own recording; the pole 1.5 to 5 m away in free space,
    reachable from the start (a grid search in the window around it).

    ## Episode End
    Terminated on reaching or collision; truncated after 20 targets, or when the robot leaves
    the recorded coverage (no recorded pose within ``max_offset``: ``info["in_coverage"]`` is
    False).

    ## Info
    As SimpleRoom, plus ``recording_index`` (the replayed scan), ``recording_offset`` and
    ``in_coverage``. ``room_seed`` names the episode's start and pole.

    ## Arguments
    ``room``: :class:`ReplayConfig` (dataset, range, map resolution, coverage tolerance, pole,
    what to do with odometry-only poses);
    ``task``, ``goal_in_observation`` (default True), ``numeric_info`` and ``render_mode`` as
    SimpleRoom (the replay's own info values are numbers already). The lidar is the
    recording's (noise off: the scans are real); ``backend`` is always the replay.

    ## Version History
    - v0: initial release; any recording as ``dataset``, odometry-only poses refused.
    """

    room_type: ClassVar[type] = ReplayConfig
    default_goal_in_observation: ClassVar[bool] = True

    def __init__(
        self,
        *,
        room: ReplayConfig | Mapping[str, Any] | None = None,
        task: TaskConfig | Mapping[str, Any] | None = None,
        goal_in_observation: bool | None = None,
        numeric_info: bool = False,
        render_mode: str | None = None,
    ) -> None:
        from lidar_nav_envs._validation import coerce_config
        from lidar_nav_envs.sim.replay import ReplayBackend

        config = coerce_config(ReplayConfig, room, "room")
        task_config = coerce_config(TaskConfig, task, "task")
        recording = _recording(config.dataset, config.max_range, config.pose_check)
        self._recording_data = recording
        backend = ReplayBackend(
            recording.ranges,
            recording.angles,
            recording.poses,
            functools.partial(_occupancy, config),  # built (or read from cache) on first use
            robot_radius=task_config.robot_radius,
            heading_weight=config.heading_weight,
        )
        super().__init__(
            room=config,
            lidar=recording.lidar_config(),
            task=task_config,
            backend=backend,
            goal_in_observation=goal_in_observation,
            numeric_info=numeric_info,
            render_mode=render_mode,
        )

    # -- episodes ---------------------------------------------------------------------------
    @property
    def occupancy(self) -> OccupancyMap:
        """The map built from the recording (collisions, rendering)."""
        return self.backend.occupancy

    def _draw_episode(self, options: dict[str, Any]) -> tuple[World, int, FloatArray]:
        if "world" in options:
            raise ValueError(
                "RealScanReplay-v0 replays a recording: options['world'] is not "
                "supported (use room_seed or robot_pose)"
            )
        room_seed = options.get("room_seed")
        if room_seed is None:
            room_seed = int(self.np_random.integers(0, 2**63 - 1))
        rng = np.random.default_rng(int(room_seed))
        occupancy = self.occupancy
        r = self.task.robot_radius
        poses = self._recording_data.poses
        if options.get("robot_pose") is not None:
            pose = np.asarray(options["robot_pose"], dtype=np.float64)
            if pose.shape != (3,) or not np.all(np.isfinite(pose)):
                raise ValueError(f"robot_pose must be three finite numbers, got {pose!r}")
            if occupancy.clearance_at(pose[None, :2])[0] < r:
                raise ValueError(f"robot_pose {pose[:2].tolist()} is not in the map's free space")
            starts = [pose]
        else:
            clearance = occupancy.clearance_at(poses[:, :2])
            usable = np.flatnonzero(clearance >= r + self.task.start_clearance)
            starts = [
                poses[i]
                for i in rng.choice(usable, size=min(START_CANDIDATES, len(usable)), replace=False)
            ]
        for start in starts:
            pole = self._place_pole(start, rng, occupancy)
            if pole is not None:
                world = make_world(
                    walls=np.zeros((0, 5)), circles=[pole], target=0, bounds=occupancy.bounds
                )
                return world, int(room_seed), np.array(start, dtype=np.float64)
        raise WorldGenerationError("no reachable place for the pole near the start pose(s)")

    def _place_pole(
        self, start: FloatArray, rng: np.random.Generator, occupancy: OccupancyMap
    ) -> list[float] | None:
        radius = self.room.pole_diameter / 2
        r = self.task.robot_radius
        low, high = self.room.pole_distance
        distance = rng.uniform(low, high, POLE_CANDIDATES)
        angle = rng.uniform(-math.pi, math.pi, POLE_CANDIDATES)
        centres = start[None, :2] + np.column_stack(
            [distance * np.cos(angle), distance * np.sin(angle)]
        )
        ok = occupancy.clearance_at(centres) >= radius + self.room.pole_clearance
        if not ok.any():
            return None
        reachable = self._reachable_window(start, occupancy)
        for centre in centres[ok]:
            grid, region = reachable
            target = Primitives(np.zeros((0, 5)), np.array([[centre[0], centre[1], radius]]))
            near = within_distance(grid, target, radius + r + self.task.reach_distance)
            if (near & region).any():
                return [float(centre[0]), float(centre[1]), radius]
        return None

    def _reachable_window(self, start: FloatArray, occupancy: OccupancyMap):
        """Cells of a window around ``start`` from which the start is reachable."""
        h = occupancy.resolution
        grid = Grid.covering(
            (
                start[0] - REACH_WINDOW,
                start[1] - REACH_WINDOW,
                start[0] + REACH_WINDOW,
                start[1] + REACH_WINDOW,
            ),
            h,
        )
        centres = grid.centres()
        free = (occupancy.clearance_at(centres) >= self.task.robot_radius + h / 2).reshape(
            grid.nx, grid.ny
        )
        seed = np.zeros_like(free)
        i = min(grid.nx - 1, int((start[0] - grid.x_min) / h))
        j = min(grid.ny - 1, int((start[1] - grid.y_min) / h))
        seed[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2] = True
        return grid, connected_to(free, seed)

    # -- steps ------------------------------------------------------------------------------
    def step(self, action):
        observation, reward, terminated, truncated, info = super().step(action)
        if not terminated and not info["in_coverage"]:
            truncated = True
            self._episode_over = True
        return observation, reward, terminated, truncated, info

    def _info(self, event, action_clipped):
        info = super()._info(event, action_clipped)
        backend = self.backend
        info["recording_index"] = backend.last_index
        info["recording_offset"] = backend.last_offset
        info["in_coverage"] = backend.last_offset <= self.room.max_offset
        return info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from lidar_nav_envs.rendering import render_replay

        points = None
        if self._last_scan is not None:
            valid = self._last_scan > 0
            local = self.lidar.beam_directions[valid] * self._last_scan[valid, None]
            from lidar_nav_envs.geometry import to_world_frame

            points = to_world_frame(self._pose, local)
        return render_replay(
            self.occupancy, self.world, self._pose, self.task.robot_radius, points, self._last_path
        )


__all__ = ["RealScanReplayEnv", "ReplayConfig"]
