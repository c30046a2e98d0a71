"""Gymnasium conventions for every registered id: checkers, seeding, vector envs, pickling."""

from __future__ import annotations

import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from conftest import NOISELESS
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.utils.env_checker import data_equivalence
from lidar_nav_envs.wrappers import OBSERVATIONS, VECTOR_OBSERVATIONS

import lidar_nav_envs
from lidar_nav_envs import registration
from lidar_nav_envs.registration import SIMULATED_ENV_IDS as ENV_IDS
from lidar_nav_envs.task import EVENTS

ALL_IDS = [*ENV_IDS, *(f"{lidar_nav_envs.NAMESPACE}/{i}" for i in ENV_IDS)]


def rollout(env, seed: int, steps: int):
    """Observations, rewards, flags and infos of a seeded random rollout (auto-reset)."""
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    record = [(obs, info)]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        record.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            record.append(env.reset())
    return record


def test_import_registers_without_torch_or_pybullet():
    code = (
        "import sys, lidar_nav_envs, gymnasium as gym;"
        "assert 'torch' not in sys.modules and 'pybullet' not in sys.modules;"
        "assert all(i in gym.registry for i in "
        "['SimpleRoom-v0', 'ClutteredRoom-v0', 'LidarNav/SimpleRoom-v0'])"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_module_prefixed_make_works_without_prior_import():
    code = (
        "import gymnasium as gym; e = gym.make('lidar_nav_envs:SimpleRoom-v0', "
        "backend='analytic'); e.reset(seed=0); e.close()"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("env_id", ALL_IDS)
@pytest.mark.parametrize("goal", [False, True])
def test_gymnasium_checker(env_id, goal, backend):
    env = gym.make(env_id, backend=backend, goal_in_observation=goal)
    gym_check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("goal", [False, True])
def test_sb3_checker(env_id, goal):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, backend="analytic", goal_in_observation=goal)
    sb3_check_env(env.unwrapped, warn=False)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_seeded_determinism(env_id, backend):
    a = gym.make(env_id, backend=backend)
    b = gym.make(env_id, backend=backend)
    assert data_equivalence(rollout(a, 7, 200), rollout(b, 7, 200), exact=True)
    different = rollout(a, 8, 5)
    assert not data_equivalence(rollout(b, 7, 5), different)
    a.close()
    b.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_backends_see_the_same_episodes(env_id):
    """Rooms and start poses come from the seed alone, whichever backend runs."""
    infos = []
    for backend in ("pybullet", "analytic"):
        env = gym.make(env_id, backend=backend, lidar=NOISELESS)
        _, info = env.reset(seed=3)
        infos.append(info)
        env.close()
    assert infos[0]["room_seed"] == infos[1]["room_seed"]
    np.testing.assert_array_equal(infos[0]["robot_pose"], infos[1]["robot_pose"])


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec("SimpleRoom-v0", num_envs=2, vectorization_mode=mode, backend="analytic")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 1080)
    for _ in range(10):
        obs, rewards, _terminated, _truncated, infos = envs.step(envs.action_space.sample())
    assert obs.shape == (2, 1080) and rewards.shape == (2,)
    assert set(infos["event"]) <= {"none", "reached", "collision"}
    envs.close()


def test_async_vector_env_pybullet_in_subprocesses():
    envs = gym.make_vec(
        "lidar_nav_envs:SimpleRoom-v0",
        num_envs=2,
        vectorization_mode="async",
        vector_kwargs={"context": "spawn"},
    )
    obs, _ = envs.reset(seed=1)
    envs.step(envs.action_space.sample())
    assert obs.shape == (2, 1080)
    envs.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickled_env_continues_identically(env_id, backend):
    env = gym.make(env_id, backend=backend).unwrapped
    env.reset(seed=5)
    env.step(np.array([0.3, 0.1], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, size=(5, 2)).astype(np.float32)
    for action in actions:
        a, b = env.step(action), clone.step(action)
        assert data_equivalence(a, b, exact=True)
        if a[2] or a[3]:
            break
    env.close()
    clone.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render_rgb_array(env_id):
    env = gym.make(env_id, backend="analytic", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 5  # walls, floor, robot, scan, ...
    env.close()


def test_record_video_wrapper_accepts_frames(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.make("SimpleRoom-v0", backend="analytic", render_mode="rgb_array")
    env = gym.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda _: True)
    env.reset(seed=0)
    env.action_space.seed(0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        done = terminated or truncated
    env.close()
    assert list(tmp_path.glob("*.mp4"))


def test_rendering_without_mode_returns_none():
    env = gym.make("SimpleRoom-v0", backend="analytic").unwrapped
    env.reset(seed=0)
    assert env.render() is None


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.array([np.nan, 0.0]), "finite"),
        (np.array([np.inf, 0.0]), "finite"),
        (np.zeros(3), "shape"),
        (np.zeros((1, 2)), "shape"),
        (np.array(["a", "b"]), "numeric"),
        (np.array([1 + 1j, 0]), "numeric"),
        (None, "numeric"),
    ],
)
def test_bad_actions_raise_clear_errors(action, message):
    env = gym.make("SimpleRoom-v0", backend="analytic").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_list_and_integer_actions_are_accepted():
    env = gym.make("SimpleRoom-v0", backend="analytic").unwrapped
    env.reset(seed=0)
    _, _, _, _, info = env.step([0.1, 0.0])
    assert not info["action_clipped"]
    _, _, _, _, info = env.step(np.array([0, 0]))
    assert info["event"] == "none"


def test_step_before_reset_and_after_end():
    env = gym.make("SimpleRoom-v0", backend="analytic", task={"max_targets": 1}).unwrapped
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(2))
    env.reset(seed=0)
    env.step(np.zeros(2))
    with pytest.raises(gym.error.ResetNeeded, match="ended"):
        env.step(np.zeros(2))


def test_reset_options_are_checked():
    env = gym.make("SimpleRoom-v0", backend="analytic").unwrapped
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"roomseed": 3})
    with pytest.raises(ValueError, match="non-negative"):
        env.reset(options={"room_seed": -1})
    with pytest.raises(TypeError, match="World"):
        env.reset(options={"world": "a room"})


def test_room_seed_rebuilds_the_same_room():
    env = gym.make("ClutteredRoom-v0", backend="analytic").unwrapped
    _, info = env.reset(seed=11)
    world = env.world
    env.reset(seed=99, options={"room_seed": info["room_seed"]})
    assert env.world == world


def test_bad_constructor_arguments_name_the_problem():
    with pytest.raises(ValueError, match="backend"):
        gym.make("SimpleRoom-v0", backend="bullet")
    with pytest.raises(TypeError, match="num_beam"):
        gym.make("SimpleRoom-v0", lidar={"num_beam": 10})
    with pytest.raises(ValueError, match=r"LidarConfig\.num_beams"):
        gym.make("SimpleRoom-v0", lidar={"num_beams": 0})
    with pytest.raises(ValueError, match="render_mode"):
        gym.make("SimpleRoom-v0", render_mode="human3d")
    with pytest.raises(ValueError, match="observation"):
        gym.make("SimpleRoom-v0", observation="pixels")


ENV_CLASSES = {
    env_id: getattr(registration, entry_point.split(":")[1]).env_class.split(":")[1]
    for env_id, entry_point in registration.ENTRY_POINTS.items()
}
"""Every registered id (RealScanReplay-v0 too) -> the name of its env class."""


def observed(observation: str) -> dict[str, str]:
    """The ``observation=`` keywords (and the bundled encoder a latent needs) for ``make``."""
    if observation == "latent":
        return {"observation": observation, "encoder": "range-vae-simple-k16"}
    return {"observation": observation}


# The keywords are refused before the env is built, so RealScanReplay-v0 reads no recording
# here (and needs neither the `real` extra nor its data); a latent loads no encoder.
@pytest.mark.parametrize(("env_id", "cls"), ENV_CLASSES.items())
@pytest.mark.parametrize("observation", OBSERVATIONS)
def test_unknown_keyword_gets_pythons_own_words(env_id, cls, observation):
    """TorchRL's GymEnv passes frameskip= and drops it only when the TypeError says, as Python
    does, "unexpected keyword argument 'frameskip'" (issue 41)."""
    words = rf"{cls}\.__init__\(\) got an unexpected keyword argument 'frameskip'; it accepts \["
    with pytest.raises(TypeError, match=words):
        gym.make(env_id, **observed(observation), frameskip=4)
    with pytest.raises(TypeError, match="'frameskip' and an unexpected keyword argument 'bogus'"):
        gym.make(env_id, **observed(observation), frameskip=4, bogus=1)


@pytest.mark.parametrize("env_id", registration.ENV_IDS)
@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.parametrize("observation", ["scan", "latent"])
def test_unknown_keyword_to_a_vector_env_of_single_envs_gets_pythons_own_words(
    env_id, mode, observation
):
    """``make_vec``'s sync and async modes build each sub-env with ``gymnasium.make``: the
    refusal reaches the caller in the same words, naming what is accepted."""
    cls = ENV_CLASSES[env_id]
    words = rf"{cls}\.__init__\(\) got an unexpected keyword argument 'frameskip'; it accepts \["
    with pytest.raises(TypeError, match=words):
        gym.make_vec(
            f"lidar_nav_envs:{env_id}",
            2,
            vectorization_mode=mode,
            **observed(observation),
            frameskip=4,
        )


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("observation", VECTOR_OBSERVATIONS)
def test_unknown_keyword_to_a_native_vector_env_gets_pythons_own_words(env_id, observation):
    words = r"VectorEnv\.__init__\(\) got an unexpected keyword argument 'frameskip'; it accepts"
    with pytest.raises(TypeError, match=words):
        gym.make_vec(
            env_id,
            2,
            vectorization_mode="vector_entry_point",
            **observed(observation),
            frameskip=4,
        )


@pytest.mark.parametrize(
    "wrapper",
    ["RangesObservation", "OccupancyImageObservation", "LatentObservation", "OracleObservation"],
)
def test_unknown_keyword_to_a_wrapper_gets_pythons_own_words(wrapper):
    from lidar_nav_envs import wrappers

    env = gym.make("SimpleRoom-v0")
    with pytest.raises(TypeError, match="got an unexpected keyword argument 'frameskip'"):
        getattr(wrappers, wrapper)(env, frameskip=4)


def test_goal_observation_is_the_target_in_the_robot_frame():
    env = gym.make("ClutteredRoom-v0", backend="analytic").unwrapped
    obs, info = env.reset(seed=2)
    np.testing.assert_allclose(obs["goal"], info["target_relative"], rtol=1e-6)
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("backend", ["analytic", "pybullet"])
def test_target_left_out_of_the_scan_is_still_reached(env_id, backend):
    """target_in_scan=False: the beams that hit the pole see past it; reaching it still pays."""
    seen = gym.make(env_id, backend=backend, lidar=NOISELESS).unwrapped
    blind = gym.make(env_id, backend=backend, lidar=NOISELESS, target_in_scan=False).unwrapped
    scan_seen, info = seen.reset(seed=3)
    scan_blind, info_blind = blind.reset(seed=3)
    assert info["robot_pose"].tolist() == info_blind["robot_pose"].tolist()
    scan_seen = scan_seen["scan"] if isinstance(scan_seen, dict) else scan_seen
    scan_blind = scan_blind["scan"] if isinstance(scan_blind, dict) else scan_blind
    changed = ~np.isclose(scan_blind, scan_seen)
    assert changed.sum() >= 2, "the pole hides some beams' view of what stands behind it"
    assert np.all(scan_blind[changed] > scan_seen[changed])  # they see past it now
    target = info["target_relative"]
    if env_id == "SimpleRoom-v0":  # the only pole: every changed beam ended on it (0.1 m)
        angles = seen.lidar.beam_angles
        ends = scan_seen[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        assert np.all(np.linalg.norm(ends[changed] - target, axis=1) < 0.1 + 1e-3)
    # Drive straight at the pole: reached, rewarded, with or without seeing it.
    for env in (seen, blind):
        env.reset(seed=3)
        distance = float(np.linalg.norm(target))
        step = target * min(1.0, 1.9 / distance) if distance > 0 else target
        for _ in range(10):
            _, reward, terminated, _, step_info = env.step(step.astype(np.float32))
            if terminated:
                break
            step = step_info["target_relative"] * min(
                1.0, 1.9 / np.linalg.norm(step_info["target_relative"])
            )
        assert step_info["event"] == "reached" and reward == env.task.reach_reward


def test_target_in_scan_must_be_a_bool():
    with pytest.raises(TypeError, match="target_in_scan must be a bool"):
        gym.make("SimpleRoom-v0", target_in_scan="no")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_numeric_info_gives_the_event_code_and_changes_nothing_else(env_id):
    """numeric_info=True: info["event"] is EVENTS.index of the name the default env gives for
    the same seed and actions, every info value is a number or an array, the rest is equal."""
    named = rollout(gym.make(env_id, backend="analytic"), 5, 30)
    coded = rollout(gym.make(env_id, backend="analytic", numeric_info=True), 5, 30)
    assert len(named) == len(coded)
    events = set()
    for a, b in zip(named, coded, strict=True):
        name_info, code_info = a[-1], b[-1]
        assert isinstance(name_info["event"], str) and type(code_info["event"]) is int
        assert code_info["event"] == EVENTS.index(name_info["event"])
        events.add(name_info["event"])
        assert all(isinstance(v, (int, float, np.ndarray)) for v in code_info.values())
        rest = {k: v for k, v in code_info.items() if k != "event"}
        assert data_equivalence(a[:-1], b[:-1], exact=True)
        assert data_equivalence({k: name_info[k] for k in rest}, rest, exact=True)
    assert {"none", "collision"} <= events  # both kinds of step were compared


def test_an_episode_ends_as_its_event_says_by_name_or_by_code():
    """play_episodes (every evaluation's loop) reads ``info["event"]`` as a name or a code."""
    from lidar_nav_envs.episodes import play_episodes

    def straight_on(indices, observations):
        return [np.array([2.0, 0.0], dtype=np.float32)] * len(indices)

    played = [
        play_episodes(
            straight_on,
            [gym.make("SimpleRoom-v0", backend="analytic", numeric_info=numeric) for _ in range(4)],
            range(4),
        )
        for numeric in (False, True)
    ]
    assert played[0] == played[1]
    assert "collision" in {episode.outcome for episode in played[1]}


def test_numeric_info_must_be_a_bool():
    with pytest.raises(TypeError, match="numeric_info must be a bool"):
        gym.make("SimpleRoom-v0", numeric_info=1)


def test_the_last_scan_is_the_observed_scan_and_a_copy():
    env = gym.make("SimpleRoom-v0", backend="analytic")
    assert env.unwrapped.last_scan is None
    obs, _ = env.reset(seed=3)
    np.testing.assert_array_equal(env.unwrapped.last_scan, obs)
    env.unwrapped.last_scan[:] = -1.0
    np.testing.assert_array_equal(env.unwrapped.last_scan, obs)
    obs, *_ = env.step(np.array([0.5, 0.0], dtype=np.float32))
    np.testing.assert_array_equal(env.unwrapped.last_scan, obs)
    env.close()
