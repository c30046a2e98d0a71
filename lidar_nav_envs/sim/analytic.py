"""The analytic backend: exact 2D ray casting against the world description, no simulator.

Compiled with numba where it is installed (the ``[fast]`` extra): a full-circle scan then tests
each primitive only against the beams inside its angular span. Without numba the pure-numpy
:func:`lidar_nav_envs.geometry.ray_cast` gives the same results, more slowly.
"""

from __future__ import annotations

import importlib.util
import os
from types import ModuleType

import numpy as np

from lidar_nav_envs._optional import DISABLE_NUMBA_VARIABLE, compiled_kernels
from lidar_nav_envs.geometry import NO_HIT, FloatArray, Primitives, ray_cast, rotate
from lidar_nav_envs.sensor import LidarConfig
from lidar_nav_envs.sim.base import segment_direction


class _Layout:
    """Primitives laid out for the compiled kernels (yaw cosines and sines precomputed)."""

    def __init__(self, primitives: Primitives) -> None:
        self.primitives = primitives
        self.boxes = np.ascontiguousarray(primitives.boxes)
        self.box_cos = np.cos(self.boxes[:, 4])
        self.box_sin = np.sin(self.boxes[:, 4])
        self.circles = np.ascontiguousarray(primitives.circles)

    def args(self) -> tuple[np.ndarray, ...]:
        return self.boxes, self.box_cos, self.box_sin, self.circles


class PackedLayouts:
    """The worlds loaded in many analytic backends, padded into arrays for the batch kernels.

    Slot ``i`` holds one backend's scene or configuration space: ``boxes[i, :counts[i, 0]]``
    (with their yaw cosines and sines) and ``circles[i, :counts[i, 1]]``; the padding grows
    when a world needs more room.

    Args:
        count: the number of slots (robots).
    """

    def __init__(self, count: int) -> None:
        self.boxes = np.zeros((count, 0, 5))
        self.box_cos = np.zeros((count, 0))
        self.box_sin = np.zeros((count, 0))
        self.circles = np.zeros((count, 0, 3))
        self.counts = np.zeros((count, 2), dtype=np.int64)

    def fit(self, boxes: int, circles: int) -> None:
        """Grow the padding to hold ``boxes`` boxes and ``circles`` circles in each slot."""
        if boxes > self.boxes.shape[1]:
            self.boxes = _padded(self.boxes, boxes)
            self.box_cos = _padded(self.box_cos, boxes)
            self.box_sin = _padded(self.box_sin, boxes)
        if circles > self.circles.shape[1]:
            self.circles = _padded(self.circles, circles)

    def set(self, slot: int, layout: _Layout) -> None:
        """Copy ``layout`` into slot ``slot``."""
        nb, nc = len(layout.boxes), len(layout.circles)
        self.fit(nb, nc)
        self.boxes[slot, :nb] = layout.boxes
        self.box_cos[slot, :nb] = layout.box_cos
        self.box_sin[slot, :nb] = layout.box_sin
        self.circles[slot, :nc] = layout.circles
        self.counts[slot] = nb, nc

    def args(self) -> tuple[np.ndarray, ...]:
        return self.boxes, self.box_cos, self.box_sin, self.circles, self.counts


def _padded(array: np.ndarray, width: int) -> np.ndarray:
    """``array`` with its second axis grown to at least ``width`` (doubling), zero-filled."""
    grown = np.zeros((array.shape[0], max(width, 2 * array.shape[1]), *array.shape[2:]))
    grown[:, : array.shape[1]] = array
    return grown


class AnalyticBackend:
    """Exact ray casts in the world description.

    Args:
        use_numba: ``None`` (default) compiles with numba where it is installed (and
            ``LIDAR_NAV_NO_NUMBA`` is unset); ``False`` forces the numpy implementation; ``True``
            requires numba.
    """

    name = "analytic"

    def __init__(self, *, use_numba: bool | None = None) -> None:
        if use_numba not in (None, True, False):
            raise TypeError(f"use_numba must be None, True or False, got {use_numba!r}")
        if use_numba is True and (
            importlib.util.find_spec("numba") is None or os.environ.get(DISABLE_NUMBA_VARIABLE)
        ):
            raise ImportError(
                "AnalyticBackend(use_numba=True) needs numba: pip install 'lidar-nav-envs[fast]'"
            )
        self.use_numba = use_numba
        self._kernels: ModuleType | None = None  # resolved on the first load()
        self._kernels_resolved = False
        self._scene: _Layout | None = None
        self._space: _Layout | None = None
        self._ray = np.zeros((1, 2))
        self._ray_distance = np.zeros(1)
        self._ray_index = np.zeros(1, dtype=np.int64)

    @property
    def compiled(self) -> bool:
        """Whether the numba kernels are in use (known after the first ``load``)."""
        return self._kernels is not None

    def __getstate__(self) -> dict[str, object]:
        state = self.__dict__.copy()
        state["_kernels"] = None  # a module: resolved again on the next load()
        state["_kernels_resolved"] = False
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        if self._scene is not None and self._space is not None:
            self.load(self._scene.primitives, self._space.primitives)

    def load(self, scene: Primitives, configuration_space: Primitives) -> None:
        if not self._kernels_resolved:
            self._kernels = compiled_kernels() if self.use_numba is not False else None
            self._kernels_resolved = True
        self._scene = _Layout(scene)
        self._space = _Layout(configuration_space)

    @property
    def layouts(self) -> tuple[_Layout, _Layout]:
        """The loaded scene and configuration space as the compiled kernels take them."""
        return self._loaded()

    def _loaded(self) -> tuple[_Layout, _Layout]:
        if self._scene is None or self._space is None:
            raise RuntimeError("the backend has no world loaded: call load() (env.reset()) first")
        return self._scene, self._space

    def cast_scan(self, origin: FloatArray, yaw: float, lidar: LidarConfig) -> FloatArray:
        scene, _ = self._loaded()
        if self._kernels is None:
            directions = rotate(lidar.beam_directions, yaw)
            return ray_cast(origin, directions, scene.primitives, lidar.max_range)[0]
        distances = np.empty(lidar.num_beams)
        indices = np.empty(lidar.num_beams, dtype=np.int64)
        x, y = float(origin[0]), float(origin[1])
        if lidar.full_circle:
            first = lidar.angle_min + np.radians(lidar.mount_yaw_deg)
            self._kernels.cast_fan(
                x,
                y,
                yaw,
                lidar.beam_directions,
                first,
                lidar.angle_increment,
                *scene.args(),
                lidar.max_range,
                distances,
                indices,
            )
        else:
            directions = rotate(lidar.beam_directions, yaw)
            self._kernels.cast_rays(
                x, y, directions, *scene.args(), lidar.max_range, distances, indices
            )
        return distances

    def cast_path(self, start: FloatArray, end: FloatArray) -> tuple[float, int]:
        _, space = self._loaded()
        direction, length = segment_direction(start, end)
        if self._kernels is None:
            distance, index = ray_cast(start, direction[None, :], space.primitives, length)
            distance, index = float(distance[0]), int(index[0])
        else:
            self._ray[0] = direction
            self._kernels.cast_rays(
                float(start[0]),
                float(start[1]),
                self._ray,
                *space.args(),
                length,
                self._ray_distance,
                self._ray_index,
            )
            distance, index = float(self._ray_distance[0]), int(self._ray_index[0])
        return (distance, index) if index != NO_HIT else (np.inf, NO_HIT)

    def close(self) -> None:
        self._scene = None
        self._space = None
