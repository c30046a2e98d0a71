"""Gymnasium environments for 2D-lidar robot navigation.

``import lidar_nav_envs`` registers ``SimpleRoom-v0``, ``ClutteredRoom-v0`` and
``RealScanReplay-v0`` (also as ``LidarNav/...``) and imports neither torch nor pybullet; both
load when first needed.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from lidar_nav_envs.registration import ENV_IDS, NAMESPACE, register_envs

__version__ = "0.1.0"

register_envs()


def make(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` for this package's ids: ``make("SimpleRoom-v0", observation="image")``.

    Keyword arguments go to the env (``room``, ``lidar``, ``task``, ``backend``,
    ``goal_in_observation``, ``render_mode``), to the observation wrapper (``observation``,
    ``encoder``) or to ``gymnasium.make`` itself (e.g. ``max_episode_steps``).
    """
    return gym.make(env_id, **kwargs)


__all__ = ["ENV_IDS", "NAMESPACE", "__version__", "make", "register_envs"]
