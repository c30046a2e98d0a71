"""Shared test helpers: hand-built worlds and noiseless sensors."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest
from hypothesis import settings

from lidar_nav_envs.envs import SimpleRoomEnv
from lidar_nav_envs.sensor import LidarConfig
from lidar_nav_envs.worlds import make_world, rectangular_walls

# CI runs hypothesis derandomized and without an example database: a green run does not depend
# on the luck of the draw or on examples a previous run left behind. Elsewhere hypothesis draws
# afresh (and may find a new failing example; it then prints how to reproduce it).
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("dev", print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else os.environ.get("HYPOTHESIS_PROFILE", "dev"))

BACKENDS = ("pybullet", "analytic")
NOISELESS = LidarConfig(range_noise_std=0.0, dropout_probability=0.0)


@pytest.fixture(params=BACKENDS)
def backend(request) -> str:
    return request.param


def room_world(*, size=(6.0, 4.0), walls=(), boxes=(), circles=((3.0, 2.0, 0.1),), target=0):
    """A rectangular room ``[0, w] x [0, h]`` with extra walls and poles (target: a pole index)."""
    bounds = (0.0, 0.0, *size)
    all_walls = np.concatenate(
        [rectangular_walls(bounds, 0.1), np.asarray(walls, dtype=float).reshape(-1, 5)]
    )
    return make_world(walls=all_walls, boxes=boxes, circles=circles, target=target, bounds=bounds)


def env_in(world, pose, backend, **kwargs) -> SimpleRoomEnv:
    """A noiseless SimpleRoom env reset into ``world`` with the robot at ``pose``."""
    kwargs.setdefault("lidar", NOISELESS)
    env = SimpleRoomEnv(backend=backend, **kwargs)
    env.reset(seed=0, options={"world": world, "robot_pose": pose})
    return env


@pytest.fixture(autouse=True)
def _quiet_box_warning():
    # The paper's action box is [-2, 2] m; checkers recommend [-1, 1]. That advice is expected.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized.*")
        # Checking a wrapped env on purpose (the wrappers are what is under test).
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version.*")
        yield


@pytest.fixture(scope="session")
def tiny_agent_run(tmp_path_factory):
    """The folder of a tiny trained TD3 run (``agents_for_tests.train_tiny_agent``), trained
    once per test session."""
    pytest.importorskip("torch")
    pytest.importorskip("safetensors")
    from agents_for_tests import train_tiny_agent

    return train_tiny_agent(tmp_path_factory.mktemp("tiny-agent") / "run")
