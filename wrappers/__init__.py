"""Observation wrappers (importable as ``lidar_nav_envs.wrappers``).

| wrapper | observation | Dict key |
|---|---|---|
| (none: ``observation="scan"``) | ranges in metres, 0.0 = invalid | ``scan`` |
| :class:`RangesObservation` (``"ranges"``) | ranges / max_range, invalid filled | ``scan`` |
| :class:`OccupancyImageObservation` (``"image"``) | ``(1, 320, 320)`` uint8 image | ``image`` |
| :class:`LatentObservation` (``"latent"``) | a frozen encoder's latent | ``latent`` |
| :class:`OracleObservation` (``"oracle"``) | privileged: target + 8 free distances | (Box) |

Every wrapper takes the env's own scan (or ``Dict(scan, goal)``) observation and passes
``goal`` through. torch is imported only when an encoder needs it. Every wrapper records its
constructor arguments (``gymnasium.utils.RecordConstructorArgs``), so ``env.spec.make()`` rebuilds
a hand-wrapped env; an encoder given as an object is the one argument a spec cannot record.

Vector envs: :class:`RangesVectorObservation`, :class:`OccupancyImageVectorObservation` and
:class:`LatentVectorObservation` transform all sub-envs of a gymnasium vector env in one batch
(any autoreset mode), with the single-env wrapper's own transform
(:class:`BatchedLatentObservation` for latents, which the stable-baselines3 adapter
``lidar_nav_envs.sb3_adapters.VecLatentObservation`` shares); :func:`wrap_vector_observation`
picks one by name, as ``gymnasium.make_vec(id, observation=...)`` does.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from lidar_nav_envs.wrappers.latent import (
    BatchedLatentObservation,
    LatentObservation,
    LatentPipeline,
    LatentVectorObservation,
)
from lidar_nav_envs.wrappers.occupancy_image import (
    OccupancyImageObservation,
    OccupancyImageVectorObservation,
)
from lidar_nav_envs.wrappers.oracle import OracleObservation
from lidar_nav_envs.wrappers.ranges import RangesObservation, RangesVectorObservation
from lidar_nav_envs.wrappers.vector import ReportDeadWorkers, WorkerDiedError

OBSERVATIONS = ("scan", "ranges", "image", "latent", "oracle")

VECTOR_OBSERVATIONS = ("scan", "ranges", "image", "latent", "oracle")
"""The observations of the native vector envs: ``"oracle"`` computed by the env itself, the
others by the batched wrappers (which any vector env of scans takes)."""


def wrap_observation(env: gym.Env, observation: str = "scan", *, encoder: Any = None) -> gym.Env:
    """Wrap ``env`` to observe ``observation`` (one of :data:`OBSERVATIONS`).

    ``encoder`` is required for (and only used with) ``"latent"``.
    """
    _check_encoder(observation, encoder)
    if observation == "latent":
        return LatentObservation(env, encoder=encoder)
    if observation == "ranges":
        return RangesObservation(env)
    if observation == "image":
        return OccupancyImageObservation(env)
    if observation == "oracle":
        return OracleObservation(env)
    return env


def _check_encoder(observation: str, encoder: Any) -> None:
    if observation not in OBSERVATIONS:
        raise ValueError(f"unknown observation {observation!r}; choose one of {OBSERVATIONS}")
    if observation == "latent" and encoder is None:
        raise ValueError(
            "observation='latent' needs encoder=: a bundled name "
            "(lidar_nav_envs.pretrained.list_models()), 'module:attribute' or an object"
        )
    if observation != "latent" and encoder is not None:
        raise ValueError(f"encoder= is only used with observation='latent', not {observation!r}")


def wrap_vector_observation(
    env: gym.vector.VectorEnv, observation: str = "scan", *, encoder: Any = None
) -> gym.vector.VectorEnv:
    """Wrap a vector env of scans to observe ``observation`` (one of
    :data:`VECTOR_OBSERVATIONS`). ``"oracle"`` reads each sub-env's world, so only a native
    vector env built with ``oracle=True`` observes it (``gymnasium.make_vec(id,
    observation="oracle")``); it is returned as it is."""
    _check_encoder(observation, encoder)
    if observation == "latent":
        return LatentVectorObservation(env, encoder=encoder)
    if observation == "ranges":
        return RangesVectorObservation(env)
    if observation == "image":
        return OccupancyImageVectorObservation(env)
    if observation == "oracle" and not getattr(env.unwrapped, "oracle", False):
        raise ValueError(
            "observation='oracle' has no wrapper for a vector env of scans: use "
            "gymnasium.make_vec(id, observation='oracle') (a native vector env), or "
            "vectorization_mode='sync' (OracleObservation in each sub-env)"
        )
    return env


RENAMED_WRAPPERS = {"RawRangesObservation": "RangesObservation"}
"""Wrapper names used before 0.1.0 -> their names; an old one is refused with the new name."""


def __getattr__(name: str) -> Any:
    if name in RENAMED_WRAPPERS:
        raise AttributeError(f"{name} is now called {RENAMED_WRAPPERS[name]}; use that name")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "OBSERVATIONS",
    "VECTOR_OBSERVATIONS",
    "BatchedLatentObservation",
    "LatentObservation",
    "LatentPipeline",
    "LatentVectorObservation",
    "OccupancyImageObservation",
    "OccupancyImageVectorObservation",
    "OracleObservation",
    "RangesObservation",
    "RangesVectorObservation",
    "ReportDeadWorkers",
    "WorkerDiedError",
    "wrap_observation",
    "wrap_vector_observation",
]
