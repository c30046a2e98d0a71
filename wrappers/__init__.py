"""Observation wrappers (importable as ``lidar_nav_envs.wrappers``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

OBSERVATIONS = ("scan",)


def wrap_observation(env: gym.Env, observation: str = "scan", *, encoder: Any = None) -> gym.Env:
    """Wrap ``env`` so that it observes ``observation`` (``"scan"``: the env's own output)."""
    if observation not in OBSERVATIONS:
        raise ValueError(f"unknown observation {observation!r}; choose one of {OBSERVATIONS}")
    if encoder is not None:
        raise ValueError("encoder= is only used with observation='latent'")
    return env


__all__ = ["OBSERVATIONS", "wrap_observation"]
