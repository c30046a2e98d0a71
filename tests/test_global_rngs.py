"""Training and loading an agent leave the caller's global generators (Python's, numpy's,
torch's) as they were.

Regression: ``load_agent`` of a stable-baselines3 run reseeded them (SB3's ``set_random_seed``
inside ``build_agent``): ``np.random.seed(999); load_agent(run); np.random.rand()`` gave 0.5488,
the first draw of seed 0.
"""

from __future__ import annotations

import random

import numpy as np
import pytest
from budgets_for_tests import TINIEST_TD3

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import torch

from lidar_nav_envs.global_rngs import global_rngs_kept
from lidar_nav_envs.rl import AgentConfig, load_agent, train_agent

TINY = {**TINIEST_TD3, "observation": "ranges"}
ENGINES = ("batched", "sb3")


def _seed_everything() -> None:
    random.seed(999)
    np.random.seed(999)  # noqa: NPY002 (the caller's global state)
    torch.manual_seed(999)


def _draws() -> tuple[float, float, float]:
    return random.random(), float(np.random.rand()), float(torch.rand(1))  # noqa: NPY002


def _untouched_draws() -> tuple[float, float, float]:
    _seed_everything()
    return _draws()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runs")
    for engine in ENGINES:
        train_agent(AgentConfig(engine=engine, **TINY), folder / engine, progress=False)
    return folder


@pytest.mark.parametrize("engine", ENGINES)
def test_load_agent_leaves_the_callers_global_generators_alone(runs, engine):
    _seed_everything()
    load_agent(runs / engine)
    assert _draws() == _untouched_draws()


@pytest.mark.parametrize("engine", ENGINES)
def test_training_leaves_the_callers_global_generators_alone(tmp_path, engine):
    _seed_everything()
    train_agent(AgentConfig(engine=engine, **TINY), tmp_path / "run", progress=False)
    assert _draws() == _untouched_draws()


def test_a_seed_trains_the_same_sb3_agent_whatever_the_callers_generators(tmp_path):
    """The agent's own seeding stays: two callers' global states, one run."""
    curves = []
    for caller_seed in (1, 2):
        np.random.seed(caller_seed)  # noqa: NPY002 (the caller's global state)
        torch.manual_seed(caller_seed)
        run = tmp_path / f"caller-{caller_seed}"
        train_agent(AgentConfig(engine="sb3", **TINY), run, progress=False)
        curves.append((run / "evaluations.csv").read_text().splitlines())
    strip = [[",".join(line.split(",")[:5]) for line in curve] for curve in curves]
    assert strip[0] == strip[1]


def test_global_rngs_kept_restores_every_generator_after_an_error():
    _seed_everything()
    with pytest.raises(RuntimeError), global_rngs_kept():
        random.seed(0)
        np.random.seed(0)  # noqa: NPY002 (the caller's global state)
        torch.manual_seed(0)
        raise RuntimeError("inside")
    assert _draws() == _untouched_draws()
