"""The experiment's named setups: each an :class:`~lidar_nav_envs.rl.AgentConfig` override."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from lidar_nav_envs.rl import AgentConfig

PAPER_SETUPS: dict[str, dict[str, Any]] = {
    # the fast engine has no end-to-end encoder: stable-baselines3 trains this one
    "no-pretraining": {"observation": "range-encoder", "encoder": None, "engine": "sb3"},
    "range-vae": {"observation": "latent", "encoder": "range-vae-simple-k16"},
    "image-vae": {"observation": "latent", "encoder": "image-vae-simple-k16"},
    "image-beta-vae": {"observation": "latent", "encoder": "image-vae-simple-k16-beta3"},
    "oracle-observation": {"observation": "oracle", "encoder": None},
}
"""The paper's four setups plus the privileged-state ceiling."""

POLE_ENCODER = "range-vae-simple-k16-small-objects-x20"
"""The bundled encoder whose latent carries the target pole (a weighted likelihood)."""

EXTRA_SETUPS: dict[str, dict[str, Any]] = {
    "range-vae-small-objects": {"observation": "latent", "encoder": POLE_ENCODER},
    "learned-pole-blind": {
        "observation": "latent",
        "encoder": POLE_ENCODER,
        "target_in_scan": False,
    },
}
"""Beyond the paper: the latent of an encoder that carries the pole, and the same agent on
scans without the target pole (the learned pole-blind control: what exploring the room alone
achieves)."""

SETUPS: dict[str, dict[str, Any]] = {**PAPER_SETUPS, **EXTRA_SETUPS}
"""Every named setup (``lidar-nav experiment --setups``)."""

LEARNED_CONTROL = "learned-pole-blind"
"""The setup every other one is compared with, where an experiment has it."""

RENAMED_SETUPS: dict[str, str] = {"raw-vae": "range-vae"}
"""Setup names used before 0.1.0 -> their names; an old one is refused with the new name."""


def setup_config(base: AgentConfig, overrides: dict[str, Any]) -> AgentConfig:
    """``base`` with a setup's fields; a setup that trains its encoder end to end runs on
    stable-baselines3 (the fast engine has no end-to-end encoder) unless it names an engine."""
    from lidar_nav_envs.rl import END_TO_END_ENCODERS

    if overrides.get("observation", base.observation) in END_TO_END_ENCODERS:
        overrides = {"engine": "sb3", **overrides}
    return replace(base, **overrides)
