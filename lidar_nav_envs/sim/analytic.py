"""The analytic backend: exact 2D ray casting against the world description, no simulator.

Compiled with numba where it is installed (the ``[fast]`` extra); otherwise the pure-numpy
:func:`lidar_nav_envs.geometry.ray_cast` gives the same results, more slowly.
"""

from __future__ import annotations

import importlib.util

import numpy as np

from lidar_nav_envs.geometry import NO_HIT, FloatArray, Primitives, ray_cast
from lidar_nav_envs.sim.base import segment_direction


def _load_kernels():
    try:
        from lidar_nav_envs.sim import _kernels
    except ImportError:
        return None
    _kernels.warm_up()
    return _kernels


class _CompiledPrimitives:
    """Primitives laid out for the compiled kernel (yaw cosines and sines precomputed)."""

    def __init__(self, primitives: Primitives) -> None:
        self.primitives = primitives
        self.boxes = np.ascontiguousarray(primitives.boxes)
        self.box_cos = np.cos(self.boxes[:, 4])
        self.box_sin = np.sin(self.boxes[:, 4])
        self.circles = np.ascontiguousarray(primitives.circles)


class AnalyticBackend:
    """Exact ray casts in the world description.

    Args:
        use_numba: ``None`` (default) compiles with numba where it is installed; ``False`` forces
            the numpy implementation; ``True`` requires numba.
    """

    name = "analytic"

    def __init__(self, *, use_numba: bool | None = None) -> None:
        if use_numba not in (None, True, False):
            raise TypeError(f"use_numba must be None, True or False, got {use_numba!r}")
        if use_numba is True and importlib.util.find_spec("numba") is None:
            raise ImportError(
                "AnalyticBackend(use_numba=True) needs numba: pip install 'lidar-nav-envs[fast]'"
            )
        self.use_numba = use_numba
        self._kernels = None  # compiled (or loaded from numba's cache) on the first load()
        self._kernels_resolved = False
        self._scene: _CompiledPrimitives | None = None
        self._space: _CompiledPrimitives | None = None
        self._path_direction = np.zeros((1, 2))
        self._path_distance = np.zeros(1)
        self._path_index = np.zeros(1, dtype=np.int64)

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
            self._kernels = _load_kernels() if self.use_numba is not False else None
            self._kernels_resolved = True
        self._scene = _CompiledPrimitives(scene)
        self._space = _CompiledPrimitives(configuration_space)

    def _cast(
        self, target: _CompiledPrimitives | None, origin, directions, max_distance, out_d, out_i
    ) -> None:
        if target is None:
            raise RuntimeError("the backend has no world loaded: call load() (env.reset()) first")
        if self._kernels is None:
            out_d[:], out_i[:] = ray_cast(origin, directions, target.primitives, max_distance)
            return
        self._kernels.cast_rays(
            float(origin[0]),
            float(origin[1]),
            directions,
            target.boxes,
            target.box_cos,
            target.box_sin,
            target.circles,
            float(max_distance),
            out_d,
            out_i,
        )

    def cast_scan(self, origin: FloatArray, directions: FloatArray, max_range: float) -> FloatArray:
        directions = np.ascontiguousarray(directions, dtype=np.float64)
        distances = np.empty(directions.shape[0])
        indices = np.empty(directions.shape[0], dtype=np.int64)
        self._cast(self._scene, origin, directions, max_range, distances, indices)
        return distances

    def cast_path(self, start: FloatArray, end: FloatArray) -> tuple[float, int]:
        direction, length = segment_direction(start, end)
        self._path_direction[0] = direction
        self._cast(
            self._space, start, self._path_direction, length, self._path_distance, self._path_index
        )
        index = int(self._path_index[0])
        return (float(self._path_distance[0]), index) if index != NO_HIT else (np.inf, NO_HIT)

    def close(self) -> None:
        self._scene = None
        self._space = None
