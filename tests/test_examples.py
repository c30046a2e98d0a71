"""The example scripts run as documented (on tiny data and budgets)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
from budgets_for_tests import TINY_TD3

pytest.importorskip("stable_baselines3")

from lidar_nav_envs.datasets import collect, preset
from lidar_nav_envs.rl import AgentConfig, train_agent

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load_example(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_probe_agent_encoders_scores_the_learned_and_the_initial_encoder(tmp_path, capsys):
    dataset = tmp_path / "data"
    collect(preset("simple", rooms=4, trajectories_per_room=2, max_steps=4), dataset)
    budget = dict(TINY_TD3, total_steps=100, epoch_steps=50, learning_starts=60, batch_size=8)
    config = AgentConfig(observation="range-encoder", encoder=None, **budget)
    train_agent(config, tmp_path / "setup" / "seed-0", progress=False)

    example = load_example("probe_agent_encoders")
    args = ["--dataset", str(dataset), "--runs", str(tmp_path / "setup"), "--out"]
    assert example.main([*args, str(tmp_path / "out"), "--max-scans", "16"]) == 0
    results = json.loads((tmp_path / "out" / "results.json").read_text())
    names = [entry["name"] for entry in results["encoders"]]
    assert names == ["setup/seed-0", "setup/seed-0/initial"]
    assert "setup/seed-0/initial" in capsys.readouterr().out

    with pytest.raises(SystemExit, match="neither a run folder nor holds seed-"):
        example.main([*args, str(tmp_path / "none"), "--runs", str(tmp_path)])


def test_train_td3_evaluates_on_seeded_episodes_beside_the_reference_agents(capsys):
    """examples/train_td3.py's figure is the package's evaluation: episode ``i`` reset with
    seed 10,000 + i (never a training episode), its Wilson interval, and the reference agents
    on the same episodes (SB3's evaluate_policy played on from one reset instead)."""
    example = load_example("train_td3")
    played = example.main(["--steps", "200", "--eval-episodes", "6"])
    assert played.episodes == 6 and played.seed == example.EVAL_SEED == 10_000
    out = capsys.readouterr().out
    low, high = played.rate_interval("reached")
    rate = f"{played.success_rate:.2f} [{low:.2f}, {high:.2f}]"
    assert f"over 6 episodes (seeds 10,000-10,005): {rate}" in out
    assert "pole-blind walker" in out and "scripted oracle" in out
