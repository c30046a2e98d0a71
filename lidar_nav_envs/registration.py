"""The registered env ids and their entry points.

Every id is registered twice: plain (``SimpleRoom-v0``) and in the ``LidarNav`` namespace
(``LidarNav/SimpleRoom-v0``). Entry points are strings naming :class:`EnvFactory` objects, which
build the env and apply the observation wrapper that ``observation=`` asks for, so that
``gymnasium.make("SimpleRoom-v0", observation="image")`` and subprocess vector envs work alike.
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any, ClassVar

import gymnasium as gym

NAMESPACE = "LidarNav"

ENTRY_POINTS: dict[str, str] = {
    "SimpleRoom-v0": "lidar_nav_envs.registration:simple_room",
    "ClutteredRoom-v0": "lidar_nav_envs.registration:cluttered_room",
    "RealScanReplay-v0": "lidar_nav_envs.registration:real_scan_replay",
}
"""Env id -> entry point (``module:attribute``)."""

ENV_IDS: tuple[str, ...] = tuple(ENTRY_POINTS)
"""Every registered id (without namespace)."""

SIMULATED_ENV_IDS: tuple[str, ...] = ("SimpleRoom-v0", "ClutteredRoom-v0")
"""The ids whose worlds are simulated (they take ``backend=``); the rest replay recordings."""

VECTOR_ENTRY_POINTS: dict[str, str] = {
    "SimpleRoom-v0": "lidar_nav_envs.registration:simple_room_vector",
    "ClutteredRoom-v0": "lidar_nav_envs.registration:cluttered_room_vector",
}
"""Env id -> the entry point of its native vector env (``gymnasium.make_vec(id, num_envs=N,
vectorization_mode="vector_entry_point")``; see :class:`lidar_nav_envs.envs.LidarNavVectorEnv`)."""


class EnvFactory:
    """An entry point: ``factory(observation=..., encoder=..., **env_kwargs)`` -> env.

    Args:
        env_class: ``module:ClassName`` of the env, imported on first use.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, env_class: str) -> None:
        self.env_class = env_class

    def __call__(self, *, observation: str = "scan", encoder: Any = None, **env_kwargs: Any):
        return self._build((), env_kwargs, observation, encoder)

    def _build(self, args: tuple, env_kwargs: dict[str, Any], observation: str, encoder: Any):
        """The env class called with ``args`` and ``env_kwargs``, observation-wrapped."""
        module_name, class_name = self.env_class.split(":")
        env_cls = getattr(importlib.import_module(module_name), class_name)
        _check_keywords(env_cls, env_kwargs)
        env = env_cls(*args, **env_kwargs)
        from lidar_nav_envs.wrappers import wrap_observation, wrap_vector_observation

        wrap = wrap_vector_observation if args else wrap_observation
        try:
            return wrap(env, observation, encoder=encoder)
        except Exception:
            env.close()
            raise

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.env_class!r})"


class VectorEnvFactory(EnvFactory):
    """A vector entry point: ``factory(num_envs=N, observation=..., encoder=..., **env_kwargs)``
    -> a native vector env with the batched form of the observation wrapper.

    Args:
        env_class: ``module:ClassName`` of the vector env, imported on first use.
    """

    def __call__(  # type: ignore[override]
        self,
        *,
        num_envs: int = 1,
        observation: str = "scan",
        encoder: Any = None,
        **env_kwargs: Any,
    ):
        if observation == "oracle":  # the native env computes the privileged state itself
            env_kwargs = {**env_kwargs, "oracle": True}
        return self._build((num_envs,), env_kwargs, observation, encoder)


def _check_keywords(env_cls: type, env_kwargs: dict[str, Any]) -> None:
    """Refuse unknown keyword arguments with Python's own words, then name the accepted ones.

    The message starts as Python's would (``SimpleRoomEnv.__init__() got an unexpected keyword
    argument 'frameskip'``): other libraries parse it (TorchRL's ``GymEnv`` passes
    ``frameskip=`` and drops it when the env refuses it in those words).
    """
    parameters = inspect.signature(env_cls.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
        return
    accepted = [n for n, p in parameters.items() if n != "self" and p.kind is not p.VAR_POSITIONAL]
    unknown = [name for name in env_kwargs if name not in accepted]
    if unknown:
        refused = " and ".join(f"an unexpected keyword argument {name!r}" for name in unknown)
        raise TypeError(
            f"{env_cls.__name__}.__init__() got {refused}; it accepts "
            f"{sorted(accepted)} plus observation= and encoder="
        )


simple_room = EnvFactory("lidar_nav_envs.envs.simple_room:SimpleRoomEnv")
cluttered_room = EnvFactory("lidar_nav_envs.envs.cluttered_room:ClutteredRoomEnv")
real_scan_replay = EnvFactory("lidar_nav_envs.envs.real_scan_replay:RealScanReplayEnv")
simple_room_vector = VectorEnvFactory("lidar_nav_envs.envs.simple_room:SimpleRoomVectorEnv")
cluttered_room_vector = VectorEnvFactory(
    "lidar_nav_envs.envs.cluttered_room:ClutteredRoomVectorEnv"
)


def register_envs() -> None:
    """Register every id (idempotent)."""
    for env_id, entry_point in ENTRY_POINTS.items():
        for name in (env_id, f"{NAMESPACE}/{env_id}"):
            if name not in gym.registry:
                gym.register(
                    id=name,
                    entry_point=entry_point,
                    vector_entry_point=VECTOR_ENTRY_POINTS.get(env_id),
                    disable_env_checker=False,
                )
