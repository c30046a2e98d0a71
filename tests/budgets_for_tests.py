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

TINIEST_TD3 = dict(
    total_steps=40,
    epoch_steps=20,
    learning_starts=20,
    batch_size=8,
    buffer_size=200,
    eval_episodes=1,
    num_envs=2,
)
"""AgentConfig fields of a TD3 run of two epochs of 20 steps: for tests of what a run leaves
behind, not of what it learns."""
