"""Dict observations keep their space's key order on every path (gymnasium's ``Dict`` sorts its
keys: ``goal, scan``), so that code walking ``obs.values()`` sees one layout everywhere.

Regression: the single env and the native vector env returned ``scan, goal`` while the space
and ``SyncVectorEnv`` had ``goal, scan``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from encoders_for_tests import ChunkMeanEncoder
from lidar_nav_envs.wrappers import LatentVectorObservation

import lidar_nav_envs  # noqa: F401
from lidar_nav_envs.registration import SIMULATED_ENV_IDS

OBSERVATIONS = ("scan", "ranges", "image", "latent")


def _kwargs(observation: str) -> dict:
    kwargs = {"observation": observation, "goal_in_observation": True}
    if observation == "latent":
        kwargs["encoder"] = ChunkMeanEncoder(latent_dim=4)
    return kwargs


def _keys_in_order(observation, space: gym.spaces.Dict) -> None:
    assert isinstance(observation, dict)
    assert list(observation) == list(space.spaces)


@pytest.mark.parametrize("env_id", SIMULATED_ENV_IDS)
@pytest.mark.parametrize("observation", OBSERVATIONS)
def test_the_single_env_returns_the_spaces_key_order(env_id, observation):
    env = gym.make(env_id, **_kwargs(observation))
    try:
        obs, _ = env.reset(seed=0)
        _keys_in_order(obs, env.observation_space)
        obs, *_ = env.step(np.zeros(2, dtype=np.float32))
        _keys_in_order(obs, env.observation_space)
    finally:
        env.close()


@pytest.mark.parametrize("mode", ["vector_entry_point", "sync"])
@pytest.mark.parametrize("observation", OBSERVATIONS)
def test_vector_envs_return_the_spaces_key_order(mode, observation):
    same_step = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}
    envs = gym.make_vec(
        "SimpleRoom-v0",
        num_envs=2,
        vectorization_mode=mode,
        **(same_step if mode == "vector_entry_point" else {"vector_kwargs": same_step}),
        **_kwargs(observation),
    )
    try:
        obs, _ = envs.reset(seed=0)
        _keys_in_order(obs, envs.single_observation_space)
        _keys_in_order(obs, envs.observation_space)
        # a step long enough for an episode to end: the final observations keep the order too
        actions = np.full((2, 2), 2.0, dtype=np.float32)
        for _ in range(200):
            obs, *_, infos = envs.step(actions)
            _keys_in_order(obs, envs.single_observation_space)
            if "final_obs" in infos:
                for final in infos["final_obs"][infos["_final_obs"]]:
                    _keys_in_order(final, envs.single_observation_space)
                break
        else:
            pytest.fail("no episode ended in 200 steps")
    finally:
        envs.close()


def test_the_batched_latent_wrapper_on_a_native_vector_env_keeps_the_order():
    envs = gym.make_vec(
        "SimpleRoom-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        goal_in_observation=True,
    )
    wrapped = LatentVectorObservation(envs, encoder=ChunkMeanEncoder(latent_dim=4))
    try:
        obs, _ = wrapped.reset(seed=0)
        _keys_in_order(obs, wrapped.single_observation_space)
    finally:
        wrapped.close()


def test_the_replay_env_returns_the_spaces_key_order():
    pytest.importorskip("rtbdata")
    pytest.importorskip("scipy")
    env = gym.make("RealScanReplay-v0")
    try:
        obs, _ = env.reset(seed=0)
        _keys_in_order(obs, env.observation_space)
    finally:
        env.close()
