"""load_agent: a trained agent of either engine as a policy object, without unpickling."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from budgets_for_tests import TINY_TD3

pytest.importorskip("stable_baselines3")

import lidar_nav_envs
from lidar_nav_envs.experiment.jobs import stack_folder
from lidar_nav_envs.rl import AgentConfig, AgentPolicy, load_agent, train_agent, train_agents

ENCODER = "encoders_for_tests:ChunkMeanEncoder"
TINY = dict(TINY_TD3, total_steps=200)


def observations(env: gym.Env, count: int, seed: int) -> list:
    """``count`` observations of ``env`` along a seeded random walk (reset where it ends)."""
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    found = [obs]
    while len(found) < count:
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-2, 2, 2).astype(np.float32))
        if terminated or truncated:
            obs, _ = env.reset(seed=int(rng.integers(2**31)))
        found.append(obs)
    return found


@pytest.fixture(scope="module")
def experiment_setup(tmp_path_factory):
    """A batched-engine setup laid out as `lidar-nav experiment` does: seeds 0 and 1 stacked in
    `<setup>/engine-seeds-0-1/`, each seed's run folder `<setup>/seed-<k>/` beside it."""
    setup = tmp_path_factory.mktemp("experiment") / "chunks"
    config = AgentConfig(
        observation="latent", encoder=ENCODER, goal_in_observation=True, engine="batched", **TINY
    )
    train_agents(
        config,
        [0, 1],
        stack_folder(setup, [0, 1]),
        seed_folders=[setup / "seed-0", setup / "seed-1"],
        progress=False,
    )
    return setup


@pytest.fixture(scope="module")
def sb3_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("sb3") / "run"
    config = AgentConfig(observation="latent", encoder=ENCODER, engine="sb3", **TINY)
    train_agent(config, run_dir, progress=False)
    return run_dir


def engine_actions(stack, member: int, features: np.ndarray) -> np.ndarray:
    """What the engine's own learner, restored from the checkpoint, does on ``features``."""
    import torch
    from safetensors.torch import load_file

    from lidar_nav_envs.td3 import TD3Config
    from lidar_nav_envs.td3.learner import StackedTD3

    record = json.loads((stack / "engine.json").read_text())
    seeds = len(record["seeds"])
    td3 = TD3Config(**record["td3"])
    learner = StackedTD3(features.shape[1], 2, td3, [torch.Generator() for _ in range(seeds)])
    learner.load_tensors(load_file(stack / "checkpoint.safetensors"))
    stacked = np.repeat(features[None], seeds, axis=0)
    return learner.act(stacked)[member] * np.float32(2.0)


def test_a_seed_folder_of_an_experiment_loads_that_seeds_actor(experiment_setup):
    from lidar_nav_envs.td3 import ObservationBatcher

    stack = stack_folder(experiment_setup, [0, 1])
    for member, seed in enumerate((0, 1)):
        policy = load_agent(experiment_setup / f"seed-{seed}")
        assert isinstance(policy, AgentPolicy) and policy.engine == "batched"
        assert policy.config.seed == seed and policy.run_dir == experiment_setup / f"seed-{seed}"
        assert policy.steps == TINY["total_steps"]
        env = policy.make_env()
        assert env.observation_space == policy.observation_space
        assert set(policy.observation_space.spaces) == {"latent", "goal"}
        batch = observations(env, 64, seed=3)
        env.close()
        actions = policy.act(batch)
        features = ObservationBatcher(policy.observation_space)(batch)
        # the engine's stacked baddbmm and the loaded member's addmm: float32 rounding apart
        np.testing.assert_allclose(actions, engine_actions(stack, member, features), atol=1e-6)
        assert actions.dtype == np.float32 and actions.shape == (64, 2)
        assert np.all(np.abs(actions) <= 2.0)
        # one row or 64 rows: BLAS's float32 rounding differs (about 1e-6 m)
        single = np.stack([policy(obs) for obs in batch])
        np.testing.assert_allclose(single, actions, rtol=0, atol=1e-5)
    # two seeds, two agents
    assert not np.allclose(load_agent(experiment_setup / "seed-0").act(batch), actions)


def test_the_make_env_latent_is_what_the_engine_encoded(experiment_setup):
    """The loaded pipeline (the latent wrapper) and the engine's (scan env + batched encoding)
    give the same network input."""
    from lidar_nav_envs.rl.envs import scan_env
    from lidar_nav_envs.td3 import ObservationBatcher

    policy = load_agent(experiment_setup / "seed-0")
    latent_env, raw_env = policy.make_env(), scan_env(policy.config)
    mine, raw = observations(latent_env, 16, seed=5), observations(raw_env, 16, seed=5)
    engine = ObservationBatcher(
        raw_env.observation_space, encoder=policy.encoder, lidar=raw_env.unwrapped.lidar
    )
    np.testing.assert_allclose(
        ObservationBatcher(policy.observation_space)(mine), engine(raw), atol=1e-6
    )
    latent_env.close()
    raw_env.close()


def test_a_train_run_of_the_batched_engine_loads(tmp_path):
    config = AgentConfig(observation="ranges", encoder=None, **TINY)
    train_agent(config, tmp_path / "run", progress=False)
    policy = lidar_nav_envs.load_agent(tmp_path / "run")  # the top-level face
    env = policy.make_env()
    assert env.observation_space == policy.observation_space
    batch = observations(env, 8, seed=0)
    env.close()
    np.testing.assert_allclose(
        policy.act(batch), engine_actions(tmp_path / "run", 0, np.stack(batch)), atol=1e-6
    )


def test_an_sb3_run_loads_from_its_safetensors_and_acts_as_the_trained_model(sb3_run):
    from stable_baselines3 import TD3

    policy = load_agent(sb3_run)
    assert policy.engine == "sb3" and policy.config.observation == "latent"
    env = policy.make_env()
    assert env.observation_space == policy.observation_space
    batch = np.stack(observations(env, 64, seed=1))
    env.close()
    trained = TD3.load(sb3_run / "model.zip", device="cpu")  # our own run: trusted here
    expected, _ = trained.predict(batch, deterministic=True)
    np.testing.assert_array_equal(policy.act(batch), expected)  # the same float32 operations
    single = np.stack([policy(o) for o in batch])
    np.testing.assert_allclose(single, policy.act(batch), rtol=0, atol=1e-5)


def test_only_model_zip_needs_trust_pickle(sb3_run, tmp_path):
    import shutil

    older = tmp_path / "older"
    shutil.copytree(sb3_run, older)
    (older / "policy.safetensors").unlink()
    with pytest.raises(ValueError, match=r"only stable-baselines3's model\.zip.*trust_pickle=True"):
        load_agent(older)
    policy = load_agent(older, trust_pickle=True)
    batch = np.zeros((2, *policy.observation_space.shape), dtype=np.float32)
    np.testing.assert_array_equal(policy.act(batch), load_agent(sb3_run).act(batch))


def test_a_simple_room_agent_plays_in_another_env(sb3_run):
    policy = load_agent(sb3_run)
    env = policy.make_env("ClutteredRoom-v0", max_episode_steps=3)
    assert env.spec.id == "ClutteredRoom-v0"
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            break
    env.close()


def test_an_env_whose_observation_does_not_fit_is_refused_in_one_line(tmp_path):
    pytest.importorskip("rtbdata")
    config = AgentConfig(observation="latent", encoder="range-vae-simple-k16", **TINY)
    train_agent(config, tmp_path / "run", progress=False)
    policy = load_agent(tmp_path / "run")  # a range VAE of 1080 beams; Killian's replay has 180
    with pytest.raises(ValueError, match=r"does not fit RealScanReplay-v0") as caught:
        policy.make_env("RealScanReplay-v0")
    assert "\n" not in str(caught.value)


def test_a_transfer_to_an_unknown_env_is_refused(sb3_run):
    with pytest.raises(ValueError, match=r"not registered"):
        load_agent(sb3_run).make_env("SimpleRom-v0")


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda root: root / "missing", r"is not an agent's run folder: it does not exist"),
        (lambda root: root, r"is not an agent's run folder: it has no config\.json"),
        (lambda root: root / "engine-seeds-0-1", r"engine's folder of a stack of seeds \[0, 1\]"),
    ],
)
def test_a_folder_without_an_agent_is_refused_in_one_line(experiment_setup, make, message):
    with pytest.raises(ValueError, match=message) as caught:
        load_agent(make(experiment_setup))
    assert "\n" not in str(caught.value)


def test_a_vae_run_folder_is_refused(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"model": "range", "latent_dim": 16}))
    with pytest.raises(ValueError, match=r"records no observation"):
        load_agent(tmp_path)


def test_a_seed_folder_without_its_stack_is_refused(experiment_setup, tmp_path):
    lonely = tmp_path / "setup" / "seed-0"
    lonely.mkdir(parents=True)
    (lonely / "config.json").write_text((experiment_setup / "seed-0" / "config.json").read_text())
    with pytest.raises(ValueError, match=r"holds that seed's engine state"):
        load_agent(lonely)


def test_importing_the_package_leaves_torch_unloaded():
    import subprocess
    import sys

    code = (
        "import sys, lidar_nav_envs; lidar_nav_envs.load_agent; "
        "assert 'torch' not in sys.modules, 'torch'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_an_agent_whose_encoder_takes_any_beam_count_acts_on_the_real_recording(
    experiment_setup,
):
    pytest.importorskip("rtbdata")
    policy = load_agent(experiment_setup / "seed-0")  # chunk means: any number of beams
    env = policy.make_env("RealScanReplay-v0")
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        action = policy(obs)
        assert env.action_space.contains(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    env.close()
