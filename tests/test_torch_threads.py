"""One seed, one run: training sets torch's thread count from its config, from the CLI and
from Python alike, records it, and gives the caller's count back.

Regression: ``train_agent`` kept the caller's thread count (torch's default: one per core)
while ``lidar-nav train`` forced one; fp32 latents differ by about 1e-6 between thread counts
and TD3 amplifies it (final success 0.2 against 0.6 after 1,000 steps).
"""

from __future__ import annotations

import json

import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import torch

from lidar_nav_envs.cli import main
from lidar_nav_envs.io import read_csv_rows
from lidar_nav_envs.rl import AgentConfig, train_agent

# past the default learning_starts (1,000 steps), so that the networks train
CLI_FLAGS = ["--steps", "1010", "--epoch-steps", "505", "--eval-episodes", "1",
             "--num-envs", "2", "--batch-size", "8", "--obs", "oracle",
             "--device", "cpu"]  # fmt: skip
SAME_CONFIG = {"observation": "oracle", "encoder": None, "total_steps": 1010,
               "epoch_steps": 505, "eval_episodes": 1, "num_envs": 2, "batch_size": 8}  # fmt: skip
NUMBERS = ("epoch", "steps", "mean_reward", "success_rate", "collision_rate")
"""The columns of evaluations.csv that the run computes (the rest are wall-clock figures)."""


def numbers(run_dir) -> list[tuple[str, ...]]:
    return [tuple(row[c] for c in NUMBERS) for row in read_csv_rows(run_dir / "evaluations.csv")]


def recorded_threads(run_dir) -> list[int]:
    record = json.loads((run_dir / "config.json").read_text())
    return [record["torch_threads"], *(m["torch_threads"] for m in record["machines"])]


@pytest.fixture
def callers_threads():
    """The caller runs torch on two threads (its default on a two-core machine)."""
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield 2
    torch.set_num_threads(before)


@pytest.mark.parametrize("engine", ["batched", "sb3"])
def test_the_cli_and_python_train_the_same_run_of_one_config(engine, tmp_path, callers_threads):
    cli_run, python_run = tmp_path / "cli", tmp_path / "python"
    argv = ["train", *CLI_FLAGS, "--engine", engine, "--run-dir", str(cli_run)]
    assert main(argv) == 0
    assert torch.get_num_threads() == callers_threads
    train_agent(AgentConfig(engine=engine, **SAME_CONFIG), python_run, progress=False)
    assert torch.get_num_threads() == callers_threads
    assert recorded_threads(cli_run) == recorded_threads(python_run) == [1, 1]
    assert numbers(cli_run) == numbers(python_run)
    assert len(numbers(python_run)) == 2


def test_the_thread_count_is_the_configs_while_training_and_the_callers_after(
    tmp_path, callers_threads, monkeypatch
):
    from lidar_nav_envs.rl import runs

    seen, plot = [], runs.plot_learning_curve

    def plot_and_note_threads(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return plot(*args, **kwargs)

    monkeypatch.setattr(runs, "plot_learning_curve", plot_and_note_threads)
    config = AgentConfig(
        observation="oracle", encoder=None, torch_threads=3, total_steps=40, epoch_steps=20,
        learning_starts=20, batch_size=8, eval_episodes=1, num_envs=2,
    )  # fmt: skip
    train_agent(config, tmp_path / "run", progress=False)
    assert seen == [3, 3]
    assert torch.get_num_threads() == callers_threads
    assert recorded_threads(tmp_path / "run") == [3, 3]


@pytest.mark.parametrize("threads", [0, -1, 1.5, "2", True])
def test_a_bad_thread_count_is_refused_by_name(threads):
    with pytest.raises((TypeError, ValueError), match=r"AgentConfig\.torch_threads"):
        AgentConfig(torch_threads=threads)


def test_a_run_recorded_before_the_field_is_a_one_thread_run(tmp_path):
    from lidar_nav_envs.rl.config import read_agent_config, recorded_config

    record = recorded_config(AgentConfig(observation="oracle", encoder=None))
    del record["torch_threads"]
    (tmp_path / "config.json").write_text(json.dumps(record))
    assert read_agent_config(tmp_path).torch_threads == 1
