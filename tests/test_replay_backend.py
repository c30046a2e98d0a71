"""The replay backend on synthetic recordings (no map or dataset needed): at a recorded pose the
re-projected scan is the recording, for every fan of the FLASER table and for other fans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidar_nav_envs.geometry import Primitives
from lidar_nav_envs.readers import RecordedScans, flaser_geometry
from lidar_nav_envs.sim.replay import ReplayBackend

NOTHING = Primitives(np.zeros((0, 5)), np.zeros((0, 3)))


def recording(angles: np.ndarray, scans: int = 40, seed: int = 0) -> RecordedScans:
    """Scans with a return under 10 m on every beam, at random poses (headings past +-pi)."""
    rng = np.random.default_rng(seed)
    ranges = np.round(rng.uniform(0.5, 9.5, (scans, angles.size)), 2)
    poses = np.column_stack(
        [rng.uniform(-5, 5, scans), rng.uniform(-5, 5, scans), rng.uniform(-7, 7, scans)]
    )
    return RecordedScans(ranges=ranges, angles=angles, max_range=10.0, poses=poses)


def backend(scans: RecordedScans) -> ReplayBackend:
    replay = ReplayBackend(scans.ranges, scans.angles, scans.poses, lambda: None, robot_radius=0.2)
    replay.load(NOTHING, NOTHING)
    return replay


def replayed(replay: ReplayBackend, scans: RecordedScans, index: int) -> np.ndarray:
    pose = scans.poses[index]
    distances = replay.cast_scan(pose[:2], float(pose[2]), scans.lidar_config())
    return np.where(np.isfinite(distances), distances, 0.0)


FANS = {
    "flaser-180": flaser_geometry(180),
    "flaser-181": flaser_geometry(181),  # the +90 degree beam was lost (issue 30)
    "flaser-360": flaser_geometry(360),
    "flaser-361": flaser_geometry(361),
    "flaser-401": flaser_geometry(401),
    "off-centre-239-deg": (math.radians(-100.0), math.radians(239.0 / 680)),
}


@pytest.mark.parametrize("fan", sorted(FANS))
def test_replay_at_a_recorded_pose_gives_back_every_beam_of_the_recording(fan):
    first, step = FANS[fan]
    count = 681 if fan.startswith("off") else int(fan.split("-")[1])
    scans = recording(first + step * np.arange(count))
    replay = backend(scans)
    for index in range(len(scans)):
        np.testing.assert_allclose(replayed(replay, scans, index), scans.ranges[index], atol=1e-4)


def test_replay_of_a_full_circle_gives_back_every_beam():
    n = 360
    scans = recording(-math.pi + 2 * math.pi / n * np.arange(n))
    replay = backend(scans)
    for index in range(len(scans)):
        np.testing.assert_allclose(replayed(replay, scans, index), scans.ranges[index], atol=1e-4)


def test_points_just_outside_a_fan_go_to_its_edge_beams_alike_on_both_sides():
    first, step = flaser_geometry(181)
    angles = first + step * np.arange(181)
    # One scan that sees nothing but four points 2 m away: 0.4 and 0.6 steps outside each edge.
    scans = RecordedScans(
        ranges=np.zeros((1, 181)), angles=angles, max_range=10.0, poses=[[0, 0, 0]]
    )
    replay = backend(scans)
    outside = np.array([0.6, 0.4, 0.4, 0.6]) * step
    bearings = np.array([angles[0], angles[0], angles[-1], angles[-1]]) + [-1, -1, 1, 1] * outside
    replay.end_points = 2.0 * np.stack([np.cos(bearings), np.sin(bearings)], axis=-1)[None]
    scan = replayed(replay, scans, 0)
    assert scan[0] == pytest.approx(2.0) and scan[-1] == pytest.approx(2.0)  # 0.4 steps out
    assert np.count_nonzero(scan) == 2  # 0.6 steps out: outside the fan, on both sides


def test_replay_env_at_a_recorded_pose_of_a_181_beam_recording_sees_its_last_beam(tmp_path):
    pytest.importorskip("scipy")
    import gymnasium as gym
    from recordings_for_tests import two_laps

    import lidar_nav_envs  # noqa: F401

    laps = two_laps()
    room = {"dataset": laps, "cache_dir": str(tmp_path)}
    env = gym.make("RealScanReplay-v0", room=room, goal_in_observation=False)
    try:
        recording = env.unwrapped._recording_data  # the laps cut at the env's 10 m
        seen = 0
        for seed in range(12):
            scan, info = env.reset(seed=seed)
            assert info["recording_offset"] == 0.0
            recorded = recording.ranges[info["recording_index"]]
            differs = np.abs(scan - recorded) > 1e-4
            # Only the pole changes a beam: a return on the pole, shorter than the recorded one
            # or where there was none; no beam loses its return.
            pole = scan[differs]
            assert np.all((pole > 0) & ((pole < recorded[differs]) | (recorded[differs] == 0)))
            seen += bool(recorded[-1] > 0)
        assert seen >= 6  # the +90 degree beam had a return, and kept it
    finally:
        env.close()


def test_replay_env_warns_that_a_single_pass_could_not_be_checked(tmp_path):
    pytest.importorskip("scipy")
    import gymnasium as gym
    from recordings_for_tests import two_laps

    import lidar_nav_envs  # noqa: F401
    from lidar_nav_envs.readers import PoseWarning

    single = two_laps().subset(np.arange(80))
    with pytest.warns(PoseWarning, match="could not be checked: the robot never came back"):
        gym.make("RealScanReplay-v0", room={"dataset": single, "cache_dir": str(tmp_path)}).close()
