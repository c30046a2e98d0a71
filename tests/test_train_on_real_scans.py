"""Training on the real-scan replay env (MIT Killian Court; needs the [real] extra).

Regression: ``lidar-nav train --env RealScanReplay-v0`` ended in ``TypeError: RealScanReplayEnv
got unknown keyword argument(s) ['backend']`` from the reference agents' evaluation, leaving a
run folder with only ``config.json``.
"""

from __future__ import annotations

import json

import pytest
from budgets_for_tests import TINIEST_TD3

pytest.importorskip("rtbdata")
pytest.importorskip("scipy")

from lidar_nav_envs.io import read_csv_rows
from lidar_nav_envs.rl import AgentConfig, train_agent

TINY = TINIEST_TD3


@pytest.mark.parametrize("engine", ["batched", "sb3"])
def test_training_on_the_replay_env_evaluates_the_reference_agents_without_a_backend(
    engine, tmp_path
):
    config = AgentConfig(env_id="RealScanReplay-v0", observation="ranges", engine=engine, **TINY)
    result = train_agent(config, tmp_path / "run", progress=False, device="cpu")
    references = json.loads((tmp_path / "run" / "references.json").read_text())
    assert set(references) == {"random", "pole-blind", "scripted-oracle"}
    assert [int(r["steps"]) for r in read_csv_rows(tmp_path / "run" / "evaluations.csv")] == [
        20,
        40,
    ]
    assert result.steps == 40
