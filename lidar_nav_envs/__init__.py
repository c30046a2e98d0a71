"""Gymnasium environments for 2D-lidar robot navigation.

``import lidar_nav_envs`` registers ``SimpleRoom-v0``, ``ClutteredRoom-v0`` and
``RealScanReplay-v0`` (also as ``LidarNav/...``) and imports neither torch nor pybullet; both
load when first needed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym

from lidar_nav_envs.registration import ENV_IDS, NAMESPACE, register_envs

__version__ = "0.1.0"

if TYPE_CHECKING:
    from lidar_nav_envs.rl.policy import load_agent

register_envs()


def make(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` for this package's ids: ``make("SimpleRoom-v0", observation="image")``.

    Keyword arguments go to the env (``room``, ``lidar``, ``task``, ``backend``,
    ``goal_in_observation``, ``render_mode``), to the observation wrapper (``observation``,
    ``encoder``) or to ``gymnasium.make`` itself (e.g. ``max_episode_steps``).
    """
    return gym.make(env_id, **kwargs)


def __getattr__(name: str) -> Any:
    """``lidar_nav_envs.load_agent``: :func:`lidar_nav_envs.rl.load_agent`, imported on first use
    (so that ``import lidar_nav_envs`` loads neither the RL layer nor torch)."""
    if name == "load_agent":
        from lidar_nav_envs.rl.policy import load_agent

        return load_agent
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ENV_IDS", "NAMESPACE", "__version__", "load_agent", "make", "register_envs"]
