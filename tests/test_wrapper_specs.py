"""Hand-wrapped envs follow gymnasium's conventions: both checkers pass, ``spec.make()`` rebuilds.

Every wrapper records its constructor arguments (``gymnasium.utils.RecordConstructorArgs``);
an encoder object is the one argument a spec cannot record, and rebuilding then says so.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest
from encoders_for_tests import ChunkMeanEncoder
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.utils.env_checker import data_equivalence
from lidar_nav_envs.wrappers import (
    LatentObservation,
    LatentVectorObservation,
    OccupancyImageObservation,
    OracleObservation,
    RangesObservation,
)
from lidar_nav_envs.wrappers.latent import UnrecordedEncoder

from lidar_nav_envs import wrappers
from lidar_nav_envs.preprocessing import OccupancyImageConfig
from lidar_nav_envs.registration import ENV_IDS, SIMULATED_ENV_IDS

REPLAY_ENCODER = "range-vae-real-k16"  # 180 beams, as the replay's recorded sensor
SIMULATED_ENCODER = "range-vae-simple-k16"  # 1080 beams, as the simulated lidar
SMALL_IMAGE = OccupancyImageConfig(size=64, extent=16.0, max_range=8.0)


def bundled_encoder(env_id: str) -> str:
    """The bundled range encoder whose beam count fits ``env_id``'s lidar."""
    pytest.importorskip("torch")
    return SIMULATED_ENCODER if env_id in SIMULATED_ENV_IDS else REPLAY_ENCODER


# Every single-env wrapper, with arguments away from the defaults where it takes any, so that a
# rebuild that dropped an argument would show in the spaces or the observations.
WRAPPERS: dict[str, Callable[[gym.Env, str], gym.Env]] = {
    "RangesObservation": lambda env, _: RangesObservation(
        env, normalize=False, invalid="max_range"
    ),
    "OccupancyImageObservation": lambda env, _: OccupancyImageObservation(env, config=SMALL_IMAGE),
    "OracleObservation": lambda env, _: OracleObservation(env),
    "LatentObservation": lambda env, env_id: LatentObservation(
        env, encoder=bundled_encoder(env_id), output="sample"
    ),
}


def make_base(env_id: str, **kwargs) -> gym.Env:
    """``gym.make(env_id)``: the analytic lidar for simulated ids; the replay needs its data."""
    if env_id in SIMULATED_ENV_IDS:
        return gym.make(env_id, backend="analytic", **kwargs)
    pytest.importorskip("rtbdata")
    pytest.importorskip("scipy")
    return gym.make(env_id, **kwargs)


def rollout(env: gym.Env, seed: int, steps: int = 3) -> list:
    """Reset with ``seed``, take ``steps`` actions drawn from a generator seeded alike (resetting
    without a seed where an episode ends), and return every reset and step result."""
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    record = [env.reset(seed=seed)]
    for _ in range(steps):
        step = env.step(rng.uniform(low, high).astype(env.action_space.dtype))
        record.append(step)
        if step[2] or step[3]:
            record.append(env.reset())
    return record


@pytest.fixture(params=list(WRAPPERS))
def wrapper(request) -> str:
    return request.param


@pytest.fixture(params=ENV_IDS)
def env_id(request) -> str:
    return request.param


@pytest.fixture
def wrapped(wrapper, env_id):
    env = WRAPPERS[wrapper](make_base(env_id), env_id)
    yield env
    env.close()


def test_every_wrapper_records_its_constructor_arguments():
    classes = [
        getattr(wrappers, name)
        for name in wrappers.__all__
        if isinstance(getattr(wrappers, name), type)
        and issubclass(getattr(wrappers, name), (gym.Wrapper, gym.vector.VectorWrapper))
    ]
    assert {c.__name__ for c in classes} == {
        *WRAPPERS,
        "LatentVectorObservation",
        "OccupancyImageVectorObservation",
        "RangesVectorObservation",
        "ReportDeadWorkers",
    }, "a wrapper is missing from WRAPPERS (or from this list of vector wrappers)"
    for cls in classes:
        assert issubclass(cls, gym.utils.RecordConstructorArgs), cls.__name__


def test_hand_wrapped_env_passes_both_checkers(wrapped):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    gym_check_env(wrapped, skip_render_check=True)  # its close check runs spec.make()
    sb3_checker.check_env(wrapped, warn=False)


def test_spec_make_rebuilds_the_wrapped_env(wrapped, wrapper):
    assert wrapped.spec.additional_wrappers[-1].name == wrapper
    rebuilt = wrapped.spec.make()
    try:
        assert type(rebuilt) is type(wrapped)
        assert rebuilt.spec == wrapped.spec
        assert rebuilt.observation_space == wrapped.observation_space
        assert rebuilt.action_space == wrapped.action_space
        assert data_equivalence(rollout(wrapped, seed=7), rollout(rebuilt, seed=7), exact=True)
    finally:
        rebuilt.close()


def test_spec_survives_json_and_rebuilds():
    env = LatentObservation(make_base("SimpleRoom-v0"), encoder=bundled_encoder("SimpleRoom-v0"))
    rebuilt = EnvSpec.from_json(env.spec.to_json()).make()
    assert rebuilt.observation_space == env.observation_space
    assert data_equivalence(rollout(env, seed=3), rollout(rebuilt, seed=3), exact=True)


def test_module_attribute_encoder_is_recorded_and_rebuilt():
    spec = "encoders_for_tests:make_chunk_encoder"
    env = LatentObservation(make_base("SimpleRoom-v0"), encoder=spec, output="mean_std")
    assert env.spec.additional_wrappers[-1].kwargs["encoder"] == spec
    rebuilt = env.spec.make()
    assert rebuilt.observation_space == env.observation_space
    assert data_equivalence(rollout(env, seed=5), rollout(rebuilt, seed=5), exact=True)


def test_encoder_object_cannot_be_rebuilt_and_the_error_says_what_to_pass():
    env = LatentObservation(make_base("SimpleRoom-v0"), encoder=ChunkMeanEncoder(latent_dim=4))
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)  # the env itself works
    recorded = env.spec.additional_wrappers[-1].kwargs["encoder"]
    assert recorded == UnrecordedEncoder(
        "LatentObservation", "encoders_for_tests.ChunkMeanEncoder", None
    )
    message = r"LatentObservation cannot be rebuilt from its spec.*ChunkMeanEncoder.*module:attr"
    with pytest.raises(ValueError, match=message):
        env.spec.make()
    with pytest.raises(ValueError, match=message):
        gym_check_env(env, skip_render_check=True)


def test_bundled_encoder_object_error_names_the_bundled_model():
    pytest.importorskip("torch")
    from lidar_nav_envs.pretrained import load

    env = LatentObservation(make_base("SimpleRoom-v0"), encoder=load(SIMULATED_ENCODER))
    with pytest.raises(ValueError, match=rf"make it with encoder='{SIMULATED_ENCODER}'"):
        env.spec.make()


@pytest.mark.parametrize(
    ("observation", "encoder"),
    [("image", None), ("latent", ChunkMeanEncoder(latent_dim=4))],
)
def test_made_with_observation_rebuilds_without_wrapping_twice(observation, encoder):
    # The entry point applies the wrapper itself; its spec must not apply it a second time, and
    # an encoder object given to gym.make travels in the env's kwargs, so this rebuild works.
    env = make_base("SimpleRoom-v0", observation=observation, encoder=encoder)
    rebuilt = env.spec.make()
    assert str(rebuilt) == str(env)
    assert rebuilt.observation_space == env.observation_space
    assert data_equivalence(rollout(env, seed=2), rollout(rebuilt, seed=2), exact=True)


def make_vector(num_envs: int = 2) -> gym.vector.VectorEnv:
    return gym.make_vec("SimpleRoom-v0", num_envs, vectorization_mode="sync", backend="analytic")


def test_latent_vector_wrapper_records_what_rebuilds_it():
    # Gymnasium rebuilds no vector wrapper from a spec; like its own vector wrappers, this one
    # records its arguments, and they rebuild it.
    envs = LatentVectorObservation(
        make_vector(), encoder="encoders_for_tests:make_chunk_encoder", output="mean_std"
    )
    rebuilt = LatentVectorObservation(make_vector(), **envs._saved_kwargs)
    assert rebuilt.observation_space == envs.observation_space
    assert data_equivalence(envs.reset(seed=4), rebuilt.reset(seed=4), exact=True)
    actions = np.zeros(envs.action_space.shape, envs.action_space.dtype)
    assert data_equivalence(envs.step(actions), rebuilt.step(actions), exact=True)


def test_latent_vector_wrapper_with_an_encoder_object_says_it_cannot_be_rebuilt():
    envs = LatentVectorObservation(make_vector(), encoder=ChunkMeanEncoder(latent_dim=4))
    with pytest.raises(ValueError, match="LatentVectorObservation cannot be rebuilt"):
        LatentVectorObservation(make_vector(), **envs._saved_kwargs)
