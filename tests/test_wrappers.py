"""Observation wrappers: spaces, values, checkers, policies, and the encoder protocol."""

from __future__ import annotations

from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest
from encoders_for_tests import ChunkMeanEncoder, tiny_torch_image_encoder
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env as gym_check_env
from lidar_nav_envs.wrappers import (
    LatentObservation,
    LatentVectorObservation,
    OccupancyImageObservation,
    RangesObservation,
)

import lidar_nav_envs  # noqa: F401
from lidar_nav_envs.preprocessing import OccupancyImageConfig, occupancy_images
from lidar_nav_envs.sensor import LidarConfig

FAKE_LIDAR = LidarConfig(num_beams=12, range_noise_std=0.0, dropout_probability=0.0)


class FakeScanEnv(gym.Env):
    """No simulator: scans are seeded random ranges with some invalid beams."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, goal: bool = False) -> None:
        self.lidar = FAKE_LIDAR
        scan = spaces.Box(0.0, 10.0, shape=(12,), dtype=np.float32)
        self.observation_space = (
            spaces.Dict({"scan": scan, "goal": spaces.Box(-5, 5, (2,), np.float32)})
            if goal
            else scan
        )
        self.action_space = spaces.Box(-2, 2, (2,), np.float32)

    def _obs(self):
        scan = self.np_random.uniform(0.5, 9.5, 12).astype(np.float32)
        scan[self.np_random.random(12) < 0.2] = 0.0
        if isinstance(self.observation_space, spaces.Dict):
            return {"scan": scan, "goal": np.array([1.0, -2.0], dtype=np.float32)}
        return scan

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs(), {}

    def step(self, action):
        return self._obs(), 0.0, False, False, {}


def test_ranges_normalises_and_fills():
    env = RangesObservation(FakeScanEnv())
    raw, _ = env.env.reset(seed=0)
    obs = env.observation(raw)
    assert env.observation_space.contains(obs)
    valid = raw > 0
    np.testing.assert_allclose(obs[valid], raw[valid] / 10.0, rtol=1e-6)
    assert np.all(obs[~valid] > 0)  # filled from neighbours
    metres = RangesObservation(FakeScanEnv(), normalize=False, invalid="max_range")
    assert np.all(metres.observation(raw)[~valid] == 10.0)


def test_wrappers_pass_goal_through_and_rename_scan():
    for wrapper, key in [
        (RangesObservation, "scan"),
        (
            lambda e: OccupancyImageObservation(
                e, config=OccupancyImageConfig(size=40, extent=20.0)
            ),
            "image",
        ),
        (lambda e: LatentObservation(e, encoder=ChunkMeanEncoder(4)), "latent"),
    ]:
        env = wrapper(FakeScanEnv(goal=True))
        obs, _ = env.reset(seed=1)
        assert set(obs) == {key, "goal"}
        np.testing.assert_array_equal(obs["goal"], [1.0, -2.0])
        assert env.observation_space.contains(obs)


def test_wrappers_reject_spaces_they_cannot_handle():
    class ImageEnv(FakeScanEnv):
        def __init__(self):
            super().__init__()
            self.observation_space = spaces.Box(0, 255, (1, 8, 8), np.uint8)

    for wrapper in (RangesObservation, OccupancyImageObservation):
        with pytest.raises(TypeError, match="1-D scan"):
            wrapper(ImageEnv())
    with pytest.raises(TypeError, match="scan observation"):
        LatentObservation(_discrete_env(), encoder=ChunkMeanEncoder())


def _discrete_env():
    env = FakeScanEnv()
    env.observation_space = spaces.Discrete(3)
    return env


def test_image_wrapper_matches_preprocessing():
    config = OccupancyImageConfig(size=64, extent=20.0)
    env = OccupancyImageObservation(FakeScanEnv(), config=config)
    raw, _ = env.env.reset(seed=2)
    image = env.observation(raw)
    assert image.shape == (1, 64, 64) and image.dtype == np.uint8
    expected = occupancy_images(raw, FAKE_LIDAR, config)
    np.testing.assert_array_equal(image[0] == 255, expected)
    assert set(np.unique(image)) <= {0, 255}


def test_latent_equals_direct_encoding_batched_and_unbatched():
    encoder = ChunkMeanEncoder(latent_dim=4)
    env = LatentObservation(FakeScanEnv(), encoder=encoder)
    scans = np.stack([env.env.reset(seed=s)[0] for s in range(5)])
    one_by_one = np.stack([env.observation(scan) for scan in scans])
    direct, _ = encoder.encode(scans)
    np.testing.assert_array_equal(one_by_one, direct)
    np.testing.assert_array_equal(env.pipeline(scans, np.random.default_rng(0)), direct)


def test_latent_outputs_sample_and_mean_std():
    encoder = ChunkMeanEncoder(latent_dim=3)
    base = FakeScanEnv()
    both = LatentObservation(base, encoder=encoder, output="mean_std")
    obs, _ = both.reset(seed=0)
    assert obs.shape == (6,)
    mean, std = encoder.encode(base.reset(seed=0)[0][None])
    np.testing.assert_allclose(obs, np.concatenate([mean[0], std[0]]))
    sampled = LatentObservation(FakeScanEnv(), encoder=encoder, output="sample")
    a, _ = sampled.reset(seed=3)
    b, _ = LatentObservation(FakeScanEnv(), encoder=encoder, output="sample").reset(seed=3)
    np.testing.assert_array_equal(a, b)  # seeded through the env's np_random
    assert not np.allclose(a, encoder.encode(FakeScanEnv().reset(seed=3)[0][None])[0][0])


def test_torch_module_encoder_runs_in_eval_mode_without_grad():
    torch = pytest.importorskip("torch")
    module = tiny_torch_image_encoder(latent_dim=4)
    module.train()
    env = LatentObservation(FakeScanEnv(), encoder=module)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4,) and obs.dtype == np.float32
    assert module.training_flag_seen is False
    raw = FakeScanEnv().reset(seed=0)[0]
    image = torch.from_numpy(occupancy_images(raw, FAKE_LIDAR)[None, None].astype(np.float32))
    with torch.no_grad():
        expected = module.encode(image)[0].numpy()[0]
    np.testing.assert_allclose(obs, expected, rtol=1e-5, atol=1e-6)


def test_encoder_given_as_module_attribute_string():
    env = LatentObservation(FakeScanEnv(), encoder="encoders_for_tests:make_chunk_encoder")
    assert env.observation_space.shape == (6,)
    env = LatentObservation(FakeScanEnv(), encoder="encoders_for_tests:ChunkMeanEncoder")
    assert env.observation_space.shape == (8,)


def test_bad_encoders_fail_clearly():
    with pytest.raises(TypeError, match="lacks"):
        LatentObservation(FakeScanEnv(), encoder=object())
    with pytest.raises(ValueError, match="12"):
        LatentObservation(FakeScanEnv(), encoder=ChunkMeanEncoder(4, num_beams=1080))
    with pytest.raises(ValueError, match="cannot load encoder"):
        LatentObservation(FakeScanEnv(), encoder="no_such_module:Thing")
    with pytest.raises(KeyError, match="no-such-model"):
        LatentObservation(FakeScanEnv(), encoder="no-such-model")

    class WrongShape(ChunkMeanEncoder):
        def encode(self, inputs):
            mean, std = super().encode(inputs)
            return mean[:, :2], std

    with pytest.raises(ValueError, match="shape"):
        LatentObservation(FakeScanEnv(), encoder=WrongShape(4)).reset(seed=0)


def test_vector_latent_wrapper_equals_single_env_wrapper():
    encoder = ChunkMeanEncoder(latent_dim=4)
    vector = LatentVectorObservation(
        gym.vector.SyncVectorEnv([lambda: FakeScanEnv(goal=True)] * 3), encoder=encoder
    )
    obs, _ = vector.reset(seed=10)
    singles = [
        LatentObservation(FakeScanEnv(goal=True), encoder=encoder).reset(seed=10 + k)[0]
        for k in range(3)
    ]
    np.testing.assert_array_equal(obs["latent"], np.stack([s["latent"] for s in singles]))
    assert vector.observation_space.contains(obs)
    obs, *_ = vector.step(vector.action_space.sample())
    assert obs["latent"].shape == (3, 4)


@pytest.mark.parametrize("observation", ["scan", "ranges", "image"])
@pytest.mark.parametrize("env_id", ["SimpleRoom-v0", "ClutteredRoom-v0"])
def test_make_one_liner_and_checkers(env_id, observation):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, backend="analytic", observation=observation)
    sb3_check_env(env, warn=False)
    gym_check_env(env, skip_render_check=True)
    env.close()


def test_latent_env_passes_checkers_with_bundled_style_encoder():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(
        "SimpleRoom-v0",
        backend="analytic",
        observation="latent",
        encoder=ChunkMeanEncoder(latent_dim=8),
    )
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)
    env.close()


def test_cnn_policy_trains_on_image_env():
    from stable_baselines3 import TD3

    env = OccupancyImageObservation(
        gym.make("SimpleRoom-v0", backend="analytic"), config=OccupancyImageConfig(size=64)
    )
    model = TD3(
        "CnnPolicy",
        env,
        buffer_size=500,
        learning_starts=100,
        batch_size=16,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
    )
    model.learn(300)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action)


def test_mlp_policy_trains_on_latent_env():
    from stable_baselines3 import TD3

    env = gym.make(
        "SimpleRoom-v0",
        backend="analytic",
        observation="latent",
        encoder=tiny_torch_image_encoder(latent_dim=8),
    )
    model = TD3(
        "MlpPolicy",
        env,
        learning_starts=100,
        batch_size=32,
        policy_kwargs={"net_arch": [128, 128]},
        seed=0,
    )
    model.learn(300)
    assert env.observation_space.shape == (8,)


def test_vector_latent_samples_come_from_the_wrapper_generator_seeded_by_reset():
    def make():
        envs = gym.vector.SyncVectorEnv([lambda: FakeScanEnv()] * 2)
        return LatentVectorObservation(
            envs, encoder=ChunkMeanEncoder(latent_dim=4), output="sample"
        )

    a, b = make(), make()
    first, _ = a.reset(seed=3)
    np.testing.assert_array_equal(first, b.reset(seed=3)[0])
    assert not np.array_equal(first, a.reset(seed=4)[0])
    mean = LatentVectorObservation(
        gym.vector.SyncVectorEnv([lambda: FakeScanEnv()] * 2), encoder=ChunkMeanEncoder(4)
    ).reset(seed=3)[0]
    assert not np.array_equal(first, mean)  # samples, not the mean
