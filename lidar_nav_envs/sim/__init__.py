"""Lidar backends: pybullet (the default simulator) and an exact analytic caster.

Both read the same world description; the task code only calls :class:`LidarBackend` methods.
"""

from __future__ import annotations

from lidar_nav_envs.sim.base import LidarBackend

BACKENDS = ("pybullet", "analytic")


def make_backend(backend: str | LidarBackend) -> LidarBackend:
    """A backend by name (``"pybullet"`` or ``"analytic"``), or the given instance unchanged."""
    if isinstance(backend, str):
        if backend == "pybullet":
            from lidar_nav_envs.sim.pybullet_backend import PyBulletBackend

            return PyBulletBackend()
        if backend == "analytic":
            from lidar_nav_envs.sim.analytic import AnalyticBackend

            return AnalyticBackend()
        raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if isinstance(backend, LidarBackend):
        return backend
    raise TypeError(
        f"backend must be one of {BACKENDS} or a LidarBackend instance, "
        f"got {type(backend).__name__}"
    )


__all__ = ["BACKENDS", "LidarBackend", "make_backend"]
