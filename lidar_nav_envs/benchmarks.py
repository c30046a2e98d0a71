"""Deprecated: the encoder benchmark is :mod:`lidar_nav_envs.encoder_eval`.

This module re-exports that package's public names and warns on import; it will be removed.
The hand-written ``regularized_incomplete_beta`` and ``student_t_sf`` are gone: Welch's test
(:func:`~lidar_nav_envs.encoder_eval.welch_t_test`) uses ``scipy.stats.ttest_ind``.
"""

from __future__ import annotations

import warnings

from lidar_nav_envs.encoder_eval import *  # noqa: F403
from lidar_nav_envs.encoder_eval import __all__  # noqa: F401

warnings.warn(
    "lidar_nav_envs.benchmarks is deprecated: import lidar_nav_envs.encoder_eval instead",
    DeprecationWarning,
    stacklevel=2,
)
