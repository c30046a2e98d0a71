"""Lazy access to optional accelerations."""

from __future__ import annotations

import os
from functools import lru_cache
from types import ModuleType

DISABLE_NUMBA_VARIABLE = "LIDAR_NAV_NO_NUMBA"


@lru_cache(maxsize=1)
def compiled_kernels() -> ModuleType | None:
    """:mod:`lidar_nav_envs._compiled`, warmed up; ``None`` without numba or when the
    environment variable ``LIDAR_NAV_NO_NUMBA`` is set to a non-empty value."""
    if os.environ.get(DISABLE_NUMBA_VARIABLE):
        return None
    try:
        from lidar_nav_envs import _compiled
    except ImportError:
        return None
    _compiled.warm_up()
    return _compiled
