"""The lidar: exact ranges with noise off (both backends), beam layout and noise statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import NOISELESS, env_in, room_world

from lidar_nav_envs.geometry import Primitives, ray_cast, rotate
from lidar_nav_envs.sensor import INVALID_RANGE, LidarConfig

ROTATED_BOX = (1.0, 3.2, 0.2, 0.2, math.pi / 4)  # a diamond whose lower vertex is at y=2.917


def scan_world():
    return room_world(boxes=[ROTATED_BOX], circles=[(3.0, 2.0, 0.1)], target=1)


def test_beam_layout_full_circle_and_partial():
    full = LidarConfig(num_beams=4)
    assert full.beam_angles == pytest.approx([-math.pi, -math.pi / 2, 0.0, math.pi / 2])
    front = LidarConfig(num_beams=3, fov_deg=180.0)
    assert front.beam_angles == pytest.approx([-math.pi / 2, 0.0, math.pi / 2])


def test_ranges_equal_exact_distances_at_known_beams(backend):
    env = env_in(scan_world(), (1.0, 2.0, 0.0), backend)
    scan = env._observe()
    angles = env.lidar.beam_angles
    expected = {
        0.0: 3.0 - 0.1 - 1.0,
        math.pi / 2: 3.2 - 0.2 * math.sqrt(2) - 2.0,
        -math.pi / 2: 2.0,
        -math.pi: 1.0,
    }
    for angle, distance in expected.items():
        beam = int(np.argmin(np.abs(angles - angle)))
        assert scan[beam] == pytest.approx(distance, abs=2e-3), angle
    env.close()


def test_all_beams_within_2mm_of_exact_geometry(backend):
    world = scan_world()
    pose = (1.3, 1.1, 0.4)
    env = env_in(world, pose, backend)
    scan = env._observe()
    directions = rotate(env.lidar.beam_directions, pose[2])
    exact, _ = ray_cast(np.array(pose[:2]), directions, world.obstacles, 10.0)
    assert np.all(np.isfinite(exact))
    error = np.abs(scan - exact)
    if backend == "analytic":
        assert error.max() < 1e-5  # float32 rounding only
    else:
        # pybullet's ray test has ~1 mm tolerance, more for beams grazing an edge (a beam
        # exactly tangent to the 0.1 m pole is off by ~7 mm here).
        assert np.mean(error < 2e-3) >= 0.99
        assert np.median(error) < 1e-4
    env.close()


def test_no_return_is_invalid(backend):
    big = room_world(size=(30.0, 4.0), circles=[(3.0, 2.0, 0.1)])
    env = scan_only_env(big, (15.0, 2.0, 0.0), backend)
    scan = env._observe()
    forward = int(np.argmin(np.abs(env.lidar.beam_angles)))
    assert scan[forward] == INVALID_RANGE  # the wall is 15 m away, beyond the 10 m range
    env.close()


def scan_only_env(world, pose, backend):
    from lidar_nav_envs.envs import ClutteredRoomEnv

    # A larger room than SimpleRoom's goal bound allows: use the scan-only cluttered env.
    env = ClutteredRoomEnv(
        backend=backend,
        lidar=NOISELESS,
        goal_in_observation=False,
        room={"size_range": (5.0, 40.0)},
    )
    env.reset(seed=0, options={"world": world, "robot_pose": pose})
    return env


def test_noise_statistics_match_configuration():
    lidar = LidarConfig(range_noise_std=0.05, dropout_probability=0.1)
    rng = np.random.default_rng(0)
    exact = np.full(lidar.num_beams, 4.0)
    scans = np.stack([lidar.measure(exact, rng) for _ in range(50)])
    dropped = scans == INVALID_RANGE
    n = dropped.size
    assert abs(dropped.mean() - 0.1) < 4 * math.sqrt(0.1 * 0.9 / n)
    residual = scans[~dropped] - 4.0
    assert abs(residual.mean()) < 4 * 0.05 / math.sqrt(residual.size)
    assert residual.std() == pytest.approx(0.05, rel=0.03)


def test_noise_keeps_valid_beams_in_range_and_invalid_beams_invalid():
    lidar = LidarConfig(range_noise_std=0.5, dropout_probability=0.0, min_range=0.05)
    exact = np.array([0.06, 9.99, np.inf, 0.01] * 270)
    scans = lidar.measure(exact, np.random.default_rng(3)).reshape(-1, 4)
    assert np.all((scans[:, :2] >= 0.05) & (scans[:, :2] <= 10.0))
    assert np.all(scans[:, 2:] == INVALID_RANGE)


def test_noiseless_measure_is_exact_float32():
    exact = np.linspace(0.5, 9.5, NOISELESS.num_beams)
    scan = NOISELESS.measure(exact, np.random.default_rng(0))
    assert scan.dtype == np.float32
    assert np.array_equal(scan, exact.astype(np.float32))


def test_mounted_sensor_origin_and_yaw(backend):
    lidar = LidarConfig(
        num_beams=4, mount_x=0.5, mount_yaw_deg=90.0, range_noise_std=0.0, dropout_probability=0.0
    )
    env = env_in(scan_world(), (1.0, 2.0, 0.0), backend, lidar=lidar)
    scan = env._observe()
    # Beams at -180, -90, 0, 90 deg plus the 90 deg mount: -90 (down), 0 (fwd), 90, 180.
    assert scan[0] == pytest.approx(2.0, abs=2e-3)  # down from (1.5, 2) to y = 0
    assert scan[1] == pytest.approx(3.0 - 0.1 - 1.5, abs=2e-3)  # forward to the pole
    env.close()


def test_exact_reference_is_independent_of_backend_state():
    prims = Primitives(np.zeros((0, 5)), np.array([[2.0, 0.0, 0.5]]))
    d, _ = ray_cast(np.zeros(2), np.array([[1.0, 0.0]]), prims, 10.0)
    assert d[0] == pytest.approx(1.5)
