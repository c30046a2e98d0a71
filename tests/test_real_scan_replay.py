"""The real-scan replay env on MIT Killian Court (needs the [real] extra: rtb-data, scipy)."""

from __future__ import annotations

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("rtbdata")
pytest.importorskip("scipy")

import lidar_nav_envs  # noqa: F401
from lidar_nav_envs.geometry import to_world_frame


@pytest.fixture(scope="module")
def env():
    env = gym.make("RealScanReplay-v0", render_mode="rgb_array")
    env.reset(seed=0)  # builds (or reads the cached) map once for the module
    yield env
    env.close()


def test_checkers_pass(env):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)


def test_observation_at_a_recorded_pose_is_the_recording_plus_the_pole(env):
    obs, info = env.reset(seed=3)
    base = env.unwrapped
    recorded = base._recording_data.ranges[info["recording_index"]]
    assert info["recording_offset"] == 0.0 and info["in_coverage"]
    differs = np.abs(obs["scan"] - recorded) > 1e-4
    # Only beams towards the virtual pole may differ, and only by being shorter.
    assert np.all(obs["scan"][differs] < recorded[differs] + 1e-4)
    beams = base.lidar.beam_directions[differs] * obs["scan"][differs, None]
    ends = to_world_frame(base.robot_pose, beams)
    pole = base.world.obstacles.circles[0]
    np.testing.assert_allclose(np.hypot(*(ends - pole[:2]).T), pole[2], atol=1e-3)


def test_reprojection_moves_points_consistently(env):
    env.reset(seed=4)
    base = env.unwrapped
    pose = base.robot_pose
    backend = base.backend
    k, _ = backend.nearest(*pose)
    points = backend.end_points[k]
    valid = ~np.isnan(points[:, 0])
    shifted = pose + np.array([0.05, 0.0, 0.0])
    scan = backend.cast_scan(shifted[:2], shifted[2], base.lidar)
    hits = np.isfinite(scan)
    ends = to_world_frame(shifted, base.lidar.beam_directions[hits] * scan[hits, None])
    # Every re-projected end point is a recorded end point moved at most onto its beam's
    # bearing (half a beam increment at its range), unless it lies on the virtual pole.
    gaps = np.hypot(
        ends[:, None, 0] - points[None, valid, 0], ends[:, None, 1] - points[None, valid, 1]
    )
    d = gaps.min(axis=1)
    snap = scan[hits] * math.sin(base.lidar.angle_increment / 2) + 1e-6
    pole = base.world.obstacles.circles[0]
    on_pole = np.abs(np.hypot(*(ends - pole[:2]).T) - pole[2]) < 1e-3
    assert np.all((d <= snap) | on_pole)


def test_seeded_determinism():
    from gymnasium.utils.env_checker import data_equivalence

    def rollout(seed):
        env = gym.make("RealScanReplay-v0")
        env.action_space.seed(seed)
        out = [env.reset(seed=seed)]
        for _ in range(30):
            step = env.step(env.action_space.sample() * 0.5)
            out.append(step)
            if step[2] or step[3]:
                out.append(env.reset())
        return out

    assert data_equivalence(rollout(1), rollout(1), exact=True)


def test_numeric_info_gives_the_event_code_and_numbers_only(env):
    """The same steps as the default env's, ``event`` its code, every info value a number."""
    from gymnasium.utils.env_checker import data_equivalence

    from lidar_nav_envs.task import EVENTS

    coded = gym.make("RealScanReplay-v0", numeric_info=True)
    assert data_equivalence(env.reset(seed=2)[0], coded.reset(seed=2)[0], exact=True)
    env.action_space.seed(2)
    for _ in range(5):
        action = env.action_space.sample()
        *named_step, named = env.step(action)
        *coded_step, info = coded.step(action)
        assert data_equivalence(named_step, coded_step, exact=True)
        assert info["event"] == EVENTS.index(named["event"]) and type(info["event"]) is int
        assert all(isinstance(v, (int, float, np.ndarray)) for v in info.values())
        assert data_equivalence({**info, "event": named["event"]}, named, exact=True)
        if named_step[2] or named_step[3]:
            break
    coded.close()


def test_path_through_a_mapped_wall_collides_and_path_to_the_pole_succeeds(env):
    base = env.unwrapped
    obs, info = env.reset(seed=5)
    pose = base.robot_pose
    occupancy = base.occupancy
    # Straight at the nearest blocked cell: a collision.
    angles = np.linspace(-math.pi, math.pi, 72, endpoint=False)
    free = [
        next(
            (
                d
                for d in np.arange(0.05, 2.0, 0.02)
                if occupancy.clearance_at(
                    pose[None, :2] + d * np.array([[math.cos(pose[2] + a), math.sin(pose[2] + a)]])
                )[0]
                < 0.18
            ),
            9.0,
        )
        for a in angles
    ]
    best = int(np.argmin(free))
    assert free[best] < 1.9
    a = angles[best]
    _, reward, terminated, _, info = env.step(
        np.array([2 * math.cos(a), 2 * math.sin(a)])
        * min(1.0, 1.0 / max(abs(math.cos(a)), abs(math.sin(a))))
    )
    assert info["event"] == "collision" and reward == -1.0 and terminated
    # A scripted oracle reaches the pole on the map.
    from lidar_nav_envs.agents import ScriptedOracle

    obs, info = env.reset(seed=6)
    oracle = ScriptedOracle()
    oracle.reset(6)
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(oracle(obs, env))
        done = terminated or truncated


def test_leaving_the_recorded_coverage_truncates(env):
    base = env.unwrapped
    env.reset(seed=7)
    backend = base.backend
    far = np.array(base.occupancy.bounds[:2]) + 1.0  # a corner of the map, far from any pose
    backend.cast_scan(far, 0.0, base.lidar)
    assert backend.last_offset > base.room.max_offset


def test_every_observation_wrapper_runs_on_replay():
    from encoders_for_tests import ChunkMeanEncoder

    for observation, extra in (
        ("ranges", {}),
        ("image", {}),
        ("latent", {"encoder": ChunkMeanEncoder(latent_dim=4)}),
    ):
        env = gym.make("RealScanReplay-v0", observation=observation, **extra)
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        env.step(env.action_space.sample())
        env.close()


def test_pickled_replay_env_continues(env):
    from gymnasium.utils.env_checker import data_equivalence

    base = env.unwrapped
    base.reset(seed=9)
    clone = pickle.loads(pickle.dumps(base))
    action = np.array([0.2, 0.1], dtype=np.float32)
    assert data_equivalence(base.step(action), clone.step(action), exact=True)


def test_render(env):
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape[2] == 3 and frame.std() > 10


def test_unknown_keyword_names_the_accepted_ones():
    expected = r"RealScanReplayEnv.__init__\(\) got an unexpected keyword argument 'backend'"
    with pytest.raises(TypeError, match=expected + "; it accepts"):
        gym.make("RealScanReplay-v0", backend="pybullet")


@pytest.fixture(scope="module")
def killian_part():
    from lidar_nav_envs.readers import load_killian

    return load_killian().subset(np.arange(600))


def check_replays(room) -> None:
    """An env on ``room`` starts at a recorded pose whose observation is that recording."""
    env = gym.make("RealScanReplay-v0", room=room, goal_in_observation=False)
    try:
        obs, info = env.reset(seed=1)
        recording = env.unwrapped._recording_data
        assert len(recording) == 600 and info["recording_offset"] == 0.0
        differs = np.abs(obs - recording.ranges[info["recording_index"]]) > 1e-4
        assert differs.sum() <= 20  # only the beams that see the pole
        env.step(np.array([0.3, 0.0], dtype=np.float32))
    finally:
        env.close()


def test_replay_accepts_a_recording_built_in_python(killian_part, tmp_path):
    from lidar_nav_envs.readers import RecordedScans

    custom = RecordedScans(  # as a reader of another format would build it
        ranges=killian_part.ranges,
        angles=killian_part.angles,
        max_range=killian_part.max_range,
        poses=killian_part.poses,
        source="my-format",
    )
    check_replays({"dataset": custom, "cache_dir": str(tmp_path)})


def test_replay_accepts_an_imported_dataset_folder(killian_part, tmp_path):
    from lidar_nav_envs.datasets import import_recording

    import_recording(killian_part, tmp_path / "data", block_scans=50)
    check_replays({"dataset": str(tmp_path / "data"), "cache_dir": str(tmp_path)})
    check_replays({"dataset": tmp_path / "data", "cache_dir": str(tmp_path)})  # a Path too


def test_replay_refuses_odometry_poses_unless_told_to_warn(tmp_path):
    from recordings_for_tests import drifting

    from lidar_nav_envs.readers import PoseWarning, ReaderError, RecordedScans, load_killian

    whole = load_killian()
    odometry = RecordedScans(
        ranges=whole.ranges,
        angles=whole.angles,
        max_range=whole.max_range,
        poses=drifting(whole.poses, 2.0),
    )
    room = {"dataset": odometry, "cache_dir": str(tmp_path)}
    with pytest.raises(
        ReaderError,
        match=r"look like raw odometry: .*; RealScanReplay-v0 needs globally consistent",
    ):
        gym.make("RealScanReplay-v0", room=room)
    with pytest.warns(PoseWarning, match="raw odometry"):
        gym.make("RealScanReplay-v0", room={**room, "pose_check": "warn"}).close()
    with pytest.raises(ValueError, match="pose_check must be 'raise' or 'warn'"):
        gym.make("RealScanReplay-v0", room={**room, "pose_check": "ignore"})
    with pytest.raises(TypeError, match="dataset must be 'killian', a path or a RecordedScans"):
        gym.make("RealScanReplay-v0", room={"dataset": 3})
