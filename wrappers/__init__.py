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

Vector envs: :class:`LatentVectorObservation` encodes all sub-envs of a gymnasium vector env in
one batch (:class:`BatchedLatentObservation`, which the stable-baselines3 adapter
``lidar_nav_envs.sb3_adapters.VecLatentObservation`` shares).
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
from lidar_nav_envs.wrappers.occupancy_image import OccupancyImageObservation
from lidar_nav_envs.wrappers.oracle import OracleObservation
from lidar_nav_envs.wrappers.ranges import RangesObservation
from lidar_nav_envs.wrappers.vector import ReportDeadWorkers, WorkerDiedError

OBSERVATIONS = ("scan", "ranges", "image", "latent", "oracle")


def wrap_observation(env: gym.Env, observation: str = "scan", *, encoder: Any = None) -> gym.Env:
    """Wrap ``env`` to observe ``observation`` (one of :data:`OBSERVATIONS`).

    ``encoder`` is required for (and only used with) ``"latent"``.
    """
    if observation not in OBSERVATIONS:
        raise ValueError(f"unknown observation {observation!r}; choose one of {OBSERVATIONS}")
    if observation == "latent":
        if encoder is None:
            raise ValueError(
                "observation='latent' needs encoder=: a bundled name "
                "(lidar_nav_envs.pretrained.list_models()), 'module:attribute' or an object"
            )
        return LatentObservation(env, encoder=encoder)
    if encoder is not None:
        raise ValueError(f"encoder= is only used with observation='latent', not {observation!r}")
    if observation == "ranges":
        return RangesObservation(env)
    if observation == "image":
        return OccupancyImageObservation(env)
    if observation == "oracle":
        return OracleObservation(env)
    return env


RENAMED_WRAPPERS = {"RawRangesObservation": "RangesObservation"}
"""Wrapper names used before 0.1.0 -> their names; an old one is refused with the new name."""


def __getattr__(name: str) -> Any:
    if name in RENAMED_WRAPPERS:
        raise AttributeError(f"{name} is now called {RENAMED_WRAPPERS[name]}; use that name")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "OBSERVATIONS",
    "BatchedLatentObservation",
    "LatentObservation",
    "LatentPipeline",
    "LatentVectorObservation",
    "OccupancyImageObservation",
    "OracleObservation",
    "RangesObservation",
    "ReportDeadWorkers",
    "WorkerDiedError",
    "wrap_observation",
]
