"""A tiny trained agent for the tests that load, score and film one."""

from __future__ import annotations

from pathlib import Path

from budgets_for_tests import TINY_TD3

TINY_AGENT_ENCODER = "range-vae-simple-k16"
"""The tiny agent's frozen encoder: a bundled range VAE (its decoder gives the video's
reconstruction panel)."""


def train_tiny_agent(run_dir: Path) -> Path:
    """A batched-engine TD3 run of three short epochs on SimpleRoom-v0 latents in ``run_dir``."""
    from lidar_nav_envs.rl import AgentConfig, train_agent

    config = AgentConfig(observation="latent", encoder=TINY_AGENT_ENCODER, **TINY_TD3)
    train_agent(config, run_dir, progress=False)
    return run_dir


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    """``lidar-nav ARGV`` in this process: ``(exit code, stdout, stderr)``."""
    from lidar_nav_envs.cli import main

    try:
        code = main(list(argv))
    except SystemExit as exit:
        code = exit.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err
