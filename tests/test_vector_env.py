"""The native vector envs (``gymnasium.make_vec(id, vectorization_mode="vector_entry_point")``):
the single env's dynamics exactly, gymnasium's vector contract, the batched wrappers."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from conftest import NOISELESS
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from lidar_nav_envs.wrappers import (
    OccupancyImageObservation,
    RangesObservation,
    wrap_vector_observation,
)

from lidar_nav_envs._optional import compiled_kernels
from lidar_nav_envs.agents import PoleBlindWalker
from lidar_nav_envs.envs import LidarNavVectorEnv
from lidar_nav_envs.envs.lidar_nav_env import LidarNavEnv
from lidar_nav_envs.episodes import play_episodes
from lidar_nav_envs.registration import SIMULATED_ENV_IDS as ENV_IDS
from lidar_nav_envs.sensor import INVALID_RANGE, LidarConfig

NUMBA = pytest.param(None, id="numba")
NUMPY = pytest.param(False, id="numpy")


def make_vec(env_id: str, num_envs: int, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec(
        env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )


def sub_obs(batch, i: int):
    if isinstance(batch, dict):
        return {k: v[i] for k, v in batch.items()}
    return batch[i]


def assert_matches_single_envs(venv, singles, seed: int, steps: int, rng) -> int:
    """Step ``venv`` and the single envs ``singles`` with the same actions (NEXT_STEP autoreset
    for the singles by hand); every result must be equal. Returns the episodes that ended."""
    obs, infos = venv.reset(seed=seed)
    ended = 0
    for i, env in enumerate(singles):
        single_obs, single_info = env.reset(seed=seed + i)
        assert data_equivalence(sub_obs(obs, i), single_obs, exact=True)
        for key, value in single_info.items():
            assert data_equivalence(infos[key][i], value, exact=True) or infos[key][i] == value
    done = [False] * len(singles)
    for _ in range(steps):
        actions = rng.uniform(-2.5, 2.5, size=(len(singles), 2)).astype(np.float32)
        obs, rewards, terminated, truncated, infos = venv.step(actions)
        for i, env in enumerate(singles):
            if done[i]:
                single_obs, single_info = env.reset()
                reward, term, trunc = 0.0, False, False
            else:
                single_obs, reward, term, trunc, single_info = env.step(actions[i])
            assert data_equivalence(sub_obs(obs, i), single_obs, exact=True), (i, _)
            assert (rewards[i], terminated[i], truncated[i]) == (reward, term, trunc)
            for key, value in single_info.items():
                got = infos[key][i]
                assert data_equivalence(got, value, exact=True) or got == value, key
                assert infos[f"_{key}"][i]
            done[i] = term or trunc
            ended += done[i]
    return ended


@pytest.mark.parametrize("use_numba", [NUMBA, NUMPY])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sub_env_i_is_the_single_env_seeded_s_plus_i(env_id, use_numba):
    venv = make_vec(env_id, 3, lidar=NOISELESS, use_numba=use_numba)
    singles = [gym.make(env_id, backend="analytic", lidar=NOISELESS) for _ in range(3)]
    ended = assert_matches_single_envs(venv, singles, 11, 40, np.random.default_rng(1))
    assert ended >= 3  # autoresets were exercised
    venv.close()


def test_the_single_env_options_and_a_mounted_sensor_match_too():
    lidar = replace(NOISELESS, mount_x=0.05, mount_y=-0.02, mount_yaw_deg=10.0)
    kwargs = {"lidar": lidar, "goal_in_observation": True, "target_in_scan": False}
    venv = make_vec("SimpleRoom-v0", 2, max_episode_steps=5, **kwargs)
    singles = [
        gym.make("SimpleRoom-v0", backend="analytic", max_episode_steps=5, **kwargs)
        for _ in range(2)
    ]
    assert_matches_single_envs(venv, singles, 3, 12, np.random.default_rng(2))


@pytest.mark.parametrize("observation", ["scan", "oracle"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_vector_contract(env_id, observation):
    venv = make_vec(env_id, 4, observation=observation)
    single = gym.make(env_id, backend="analytic", observation=observation)
    assert isinstance(venv.unwrapped, LidarNavVectorEnv)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert venv.num_envs == 4
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space == batch_space(single.observation_space, 4)
    assert venv.action_space == batch_space(single.action_space, 4)
    obs, infos = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    venv.action_space.seed(0)
    pending = np.zeros(4, dtype=bool)
    for _ in range(30):
        seeds_before = infos["room_seed"].copy()
        obs, rewards, terminated, truncated, infos = venv.step(venv.action_space.sample())
        assert venv.observation_space.contains(obs)
        assert rewards.dtype == np.float64 and rewards.shape == (4,)
        assert terminated.dtype == np.bool_ and truncated.dtype == np.bool_
        # NEXT_STEP: an env that ended last step is reset now, with reward 0 and no flags
        assert np.all(rewards[pending] == 0) and not np.any((terminated | truncated)[pending])
        assert np.all(infos["targets_proposed"][pending] == 0)
        assert np.all(infos["room_seed"][pending] != seeds_before[pending])
        pending = terminated | truncated
    venv.close()


def test_seeding_is_reproducible_and_a_list_seeds_each_sub_env():
    def rollout(seed):
        venv = make_vec("ClutteredRoom-v0", 3)
        record = [venv.reset(seed=seed)]
        rng = np.random.default_rng(0)
        for _ in range(15):
            record.append(venv.step(rng.uniform(-1, 1, (3, 2)).astype(np.float32)))
        return record

    assert data_equivalence(rollout(5), rollout(5), exact=True)
    assert data_equivalence(rollout(5), rollout([5, 6, 7]), exact=True)
    assert not data_equivalence(rollout(5), rollout(6), exact=True)


def test_reset_options_go_to_every_sub_env():
    venv = make_vec("SimpleRoom-v0", 2)
    _, infos = venv.reset(seed=0, options={"room_seed": 42})
    assert list(infos["room_seed"]) == [42, 42]
    with pytest.raises(ValueError, match="unknown reset option"):
        venv.reset(options={"bogus": 1})


def test_bad_arguments_get_one_line_errors():
    with pytest.raises(ValueError, match="vectorization_mode='sync'") as error:
        make_vec("SimpleRoom-v0", 2, backend="pybullet")
    assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match="num_envs"):
        make_vec("SimpleRoom-v0", 0)
    with pytest.raises(TypeError, match="got an unexpected keyword argument 'rooms'"):
        make_vec("SimpleRoom-v0", 2, rooms=None)
    venv = make_vec("SimpleRoom-v0", 2)
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros((2, 2)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 2\)"):
        venv.step(np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(ValueError, match="numeric"):
        venv.step(np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2, 3])


def test_clipped_actions_are_reported():
    venv = make_vec("SimpleRoom-v0", 2)
    venv.reset(seed=0)
    _, _, _, _, infos = venv.step(np.array([[5.0, 0.0], [0.1, 0.1]], dtype=np.float32))
    assert list(infos["action_clipped"]) == [True, False]


def test_attributes_and_render_read_the_sub_envs():
    venv = make_vec("SimpleRoom-v0", 2, render_mode="rgb_array")
    venv.reset(seed=0)
    venv.step(np.full((2, 2), 0.3, dtype=np.float32))
    poses = venv.unwrapped.get_attr("robot_pose")
    assert len(poses) == 2 and poses[0].shape == (3,)
    frames = venv.render()
    assert len(frames) == 2 and frames[0].ndim == 3


@pytest.mark.parametrize(
    ("observation", "single_wrapper"),
    [("ranges", RangesObservation), ("image", OccupancyImageObservation)],
)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_batched_wrappers_match_the_single_env_wrappers(env_id, observation, single_wrapper):
    venv = make_vec(env_id, 2, lidar=NOISELESS, observation=observation)
    single = gym.make(env_id, backend="analytic", lidar=NOISELESS, observation=observation)
    assert venv.single_observation_space == single.observation_space
    obs, _ = venv.reset(seed=4)
    assert venv.observation_space.contains(obs)
    for i in range(2):
        assert data_equivalence(sub_obs(obs, i), single.reset(seed=4 + i)[0], exact=True)


@pytest.mark.parametrize("use_numba", [NUMBA, NUMPY])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_native_oracle_is_the_single_envs_oracle(env_id, use_numba):
    kwargs = {"lidar": NOISELESS, "observation": "oracle", "target_in_scan": False}
    venv = make_vec(env_id, 3, use_numba=use_numba, **kwargs)
    singles = [gym.make(env_id, backend="analytic", **kwargs) for _ in range(3)]
    assert venv.single_observation_space == singles[0].observation_space
    assert assert_matches_single_envs(venv, singles, 8, 30, np.random.default_rng(4)) >= 3


def test_a_vector_env_of_scans_has_no_oracle_wrapper():
    sync = gym.make_vec("SimpleRoom-v0", 2, vectorization_mode="sync", backend="analytic")
    with pytest.raises(ValueError, match=r"observation='oracle'.*native vector env"):
        wrap_vector_observation(sync, "oracle")


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_with_noise_the_reference_agent_succeeds_as_often(env_id):
    """Noise on: the pole-blind walker (which sees the noisy scan) succeeds as often in the
    vector env as in single envs, within a 99 % confidence interval."""
    episodes = 200
    singles = [gym.make(env_id, backend="analytic") for _ in range(episodes)]
    walker = PoleBlindWalker(singles[0].unwrapped.lidar)
    walker.reset(0)

    def act(indices, observations):
        return [walker(o) for o in observations]

    single_success = sum(
        e.outcome == "reached" for e in play_episodes(act, singles, range(1000, 1000 + episodes))
    )
    venv = make_vec(env_id, episodes)
    obs, _ = venv.reset(seed=1000)
    outcome = np.full(episodes, -1)
    while np.any(outcome < 0):
        actions = np.stack([walker(sub_obs(obs, i)) for i in range(episodes)])
        obs, _, terminated, truncated, infos = venv.step(actions)
        first = (outcome < 0) & (terminated | truncated)
        outcome[first] = infos["is_success"][first]
    vector_success = int(outcome.sum())
    p = (single_success + vector_success) / (2 * episodes)
    se = np.sqrt(2 * p * (1 - p) / episodes)
    assert abs(single_success - vector_success) / episodes <= 2.58 * se + 1e-9


def same_step_rollout(venv, seed: int, steps: int) -> list:
    """Every result of ``steps`` seeded random steps, infos whole (``final_obs``, ``final_info``
    and their masks included)."""
    rng = np.random.default_rng(3)
    record = [venv.reset(seed=seed)]
    for _ in range(steps):
        actions = rng.uniform(-2.5, 2.5, size=(venv.num_envs, 2)).astype(np.float32)
        record.append(venv.step(actions))
    return record


@pytest.mark.parametrize("observation", ["scan", "ranges", "oracle"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_step_autoreset_is_sync_vector_envs(env_id, observation):
    """``autoreset_mode=SAME_STEP``: with the noise off, what gymnasium's ``SyncVectorEnv`` of
    single envs gives in that mode, final observations and infos included."""
    kwargs = {"lidar": NOISELESS, "goal_in_observation": True, "observation": observation}
    venv = make_vec(
        env_id, 3, autoreset_mode=AutoresetMode.SAME_STEP, max_episode_steps=6, **kwargs
    )
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    sync = gym.vector.SyncVectorEnv(
        [lambda: gym.make(env_id, backend="analytic", max_episode_steps=6, **kwargs)] * 3,
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    native = same_step_rollout(venv, 11, 25)
    assert data_equivalence(native, same_step_rollout(sync, 11, 25), exact=True)
    assert sum("final_obs" in infos for *_, infos in native[1:]) >= 3  # episodes restarted


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_numeric_info_gives_event_codes_as_the_single_envs_and_sync_vector_envs(env_id):
    """numeric_info=True: ``event`` an int64 array of codes, the single envs' codes step by
    step, and SAME_STEP's infos (final_info too) those of a ``SyncVectorEnv`` of single envs."""
    kwargs = {"lidar": NOISELESS, "numeric_info": True}
    venv = make_vec(env_id, 3, **kwargs)
    singles = [gym.make(env_id, backend="analytic", **kwargs) for _ in range(3)]
    assert venv.reset(seed=0)[1]["event"].dtype == np.int64
    assert assert_matches_single_envs(venv, singles, 11, 40, np.random.default_rng(1)) >= 3
    kwargs = {**kwargs, "max_episode_steps": 6}
    venv = make_vec(env_id, 3, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    sync = gym.vector.SyncVectorEnv(
        [lambda: gym.make(env_id, backend="analytic", **kwargs)] * 3,
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    native = same_step_rollout(venv, 11, 25)
    assert data_equivalence(native, same_step_rollout(sync, 11, 25), exact=True)
    assert sum("final_info" in infos for *_, infos in native[1:]) >= 3  # episodes restarted


def test_autoreset_mode_is_checked():
    assert (
        make_vec("SimpleRoom-v0", 2, autoreset_mode="SameStep").metadata["autoreset_mode"]
        is AutoresetMode.SAME_STEP
    )
    with pytest.raises(ValueError, match="autoreset_mode"):
        make_vec("SimpleRoom-v0", 2, autoreset_mode=AutoresetMode.DISABLED)


def test_batched_noise_has_the_noise_model_distribution():
    """``LidarConfig.measure_batch`` (the vector env's noise: one Gaussian batch, the dropped
    beams as a binomial count of distinct beams) draws the single env's model: zero-mean noise
    of ``range_noise_std``, every beam dropped with ``dropout_probability`` alike."""
    lidar = LidarConfig(range_noise_std=0.05, dropout_probability=0.1)
    exact = np.full((64, lidar.num_beams), 4.0)
    scans = np.concatenate(
        [lidar.measure_batch(exact, np.random.default_rng(seed)) for seed in range(4)]
    )
    dropped = scans == INVALID_RANGE
    n = dropped.size
    assert abs(dropped.mean() - 0.1) < 4 * np.sqrt(0.1 * 0.9 / n)
    per_beam = dropped.mean(axis=0)  # each beam position as often (256 scans each)
    assert np.abs(per_beam - 0.1).max() < 5 * np.sqrt(0.1 * 0.9 / dropped.shape[0])
    residual = scans[~dropped] - 4.0
    assert abs(residual.mean()) < 4 * 0.05 / np.sqrt(residual.size)
    assert residual.std() == pytest.approx(0.05, rel=0.02)
    again = lidar.measure_batch(exact, np.random.default_rng(0))
    assert np.array_equal(again, scans[:64])  # reproducible from the seed


@pytest.mark.parametrize("std,dropout", [(0.05, 0.1), (0.0, 0.0), (0.5, 0.0), (0.0, 0.5)], ids=str)
def test_compiled_batched_noise_is_the_numpy_reference(std, dropout):
    kernels = compiled_kernels()
    if kernels is None:
        pytest.skip("numba not installed")
    lidar = LidarConfig(range_noise_std=std, dropout_probability=dropout)
    rng = np.random.default_rng(3)
    exact = rng.uniform(0.0, 12.0, size=(16, lidar.num_beams))
    exact[:, ::7] = np.inf
    reference = lidar.measure_batch(exact, np.random.default_rng(1))
    compiled = lidar.measure_batch(exact, np.random.default_rng(1), kernels)
    assert compiled.dtype == np.float32
    assert np.array_equal(reference, compiled)
    valid = (reference > 0) & (exact <= lidar.max_range)
    assert np.all((reference[valid] >= lidar.min_range) & (reference[valid] <= lidar.max_range))


def packed(venv) -> tuple[np.ndarray, ...]:
    """The native vector env's packed rooms, each slot cut to its counts."""
    base = venv.unwrapped
    out = []
    for layouts in (base._scenes, base._spaces):
        for slot, (nb, nc) in enumerate(layouts.counts):
            out += [layouts.boxes[slot, :nb], layouts.box_cos[slot, :nb]]
            out += [layouts.box_sin[slot, :nb], layouts.circles[slot, :nc]]
        out.append(layouts.counts)
    pieces = base._spaces.counts.sum(axis=1)
    out += [base._is_target[slot, :p] for slot, p in enumerate(pieces)]
    return (*out, base._poses, base._room_seeds, base._target_shape[:, :3])


@pytest.mark.skipif(compiled_kernels() is None, reason="the batched resets need numba")
@pytest.mark.parametrize("target_in_scan", [True, False])
def test_batched_simple_room_resets_pack_what_one_by_one_resets_pack(monkeypatch, target_in_scan):
    kwargs = {"lidar": NOISELESS, "target_in_scan": target_in_scan}
    batched = make_vec("SimpleRoom-v0", 12, **kwargs)
    batched.reset(seed=21)
    # the base class's: every sub-env one by one
    monkeypatch.setattr(
        type(batched.unwrapped), "_reset_in_batch", LidarNavVectorEnv._reset_in_batch
    )
    one_by_one = make_vec("SimpleRoom-v0", 12, **kwargs)
    one_by_one.reset(seed=21)
    assert batched.unwrapped._unloaded.all() and not one_by_one.unwrapped._unloaded.any()
    for ours, theirs in zip(packed(batched), packed(one_by_one), strict=True):
        assert np.array_equal(ours, theirs)
    worlds = batched.unwrapped.get_attr("world")  # the rooms are built when read
    assert not batched.unwrapped._unloaded.any()
    assert all(a == b for a, b in zip(worlds, one_by_one.unwrapped.get_attr("world"), strict=True))


@pytest.mark.skipif(compiled_kernels() is None, reason="the batched resets need numba")
@pytest.mark.parametrize(
    "task",
    [{"min_start_distance": 3.5}, {"min_start_distance": 3.5, "max_start_attempts": 64}],
    ids=["more candidates", "another room"],
)
def test_batched_resets_without_a_start_in_the_first_candidates_match_too(monkeypatch, task):
    venv = make_vec("SimpleRoom-v0", 24, lidar=NOISELESS, task=task)
    one_by_one = []
    original = LidarNavEnv._begin_episode

    def counted(self, seed, options):
        if self in venv.unwrapped.envs:
            one_by_one.append(seed)
        return original(self, seed, options)

    monkeypatch.setattr(LidarNavEnv, "_begin_episode", counted)
    singles = [
        gym.make("SimpleRoom-v0", backend="analytic", lidar=NOISELESS, task=task) for _ in range(24)
    ]
    assert_matches_single_envs(venv, singles, 5, 25, np.random.default_rng(3))
    assert 0 < len(one_by_one) < 24  # some sub-envs fell back, most did not
