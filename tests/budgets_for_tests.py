"""Small training budgets shared by the tests (each test file picks what it trains)."""

from __future__ import annotations

TINY_TD3 = dict(
    total_steps=300,
    epoch_steps=100,
    learning_starts=100,
    batch_size=32,
    eval_episodes=2,
    num_envs=2,
    buffer_size=2000,
)
"""AgentConfig fields of a TD3 run of three short epochs on two envs."""
