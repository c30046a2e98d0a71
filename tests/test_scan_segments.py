"""Small foreground objects in a scan: poles and boxes in front of walls, never the walls."""

from __future__ import annotations

import numpy as np
import pytest

from lidar_nav_envs.geometry import Primitives
from lidar_nav_envs.scan_segments import SmallObjectRule, small_object_beams, small_object_weights
from lidar_nav_envs.sensor import LidarConfig
from lidar_nav_envs.sim.analytic import AnalyticBackend

EXACT = LidarConfig(range_noise_std=0.0, dropout_probability=0.0)


def room_scan(poles, lidar=EXACT, origin=(3.0, 2.5), yaw=0.3):
    """Exact ranges in a 6 m x 5 m room with round poles ``(x, y, radius)``."""
    walls = np.array(
        [[3.0, -0.05, 3.1, 0.05, 0.0], [3.0, 5.05, 3.1, 0.05, 0.0],
         [-0.05, 2.5, 0.05, 2.6, 0.0], [6.05, 2.5, 0.05, 2.6, 0.0]]
    )  # fmt: skip
    scene = Primitives(boxes=walls, circles=np.array(poles, dtype=float).reshape(-1, 3))
    backend = AnalyticBackend()
    backend.load(scene, scene)
    distances = backend.cast_scan(np.array(origin), yaw, lidar)
    return np.where(np.isfinite(distances), distances, 0.0).astype(np.float32)


def beams_on(scan, lidar, centre, radius, origin=(3.0, 2.5), yaw=0.3):
    angles = lidar.beam_angles + yaw
    ends = np.asarray(origin) + scan[:, None] * np.stack([np.cos(angles), np.sin(angles)], 1)
    return (np.linalg.norm(ends - np.asarray(centre), axis=1) < radius + 1e-3) & (scan > 0)


def test_an_empty_room_has_no_small_objects():
    assert not small_object_beams(room_scan([]), EXACT).any()


@pytest.mark.parametrize("radius", [0.05, 0.1, 0.2])
def test_the_pole_beams_are_exactly_the_marked_ones(radius):
    scan = room_scan([(4.5, 3.5, radius)])
    marked = small_object_beams(scan, EXACT)
    on_pole = beams_on(scan, EXACT, (4.5, 3.5), radius)
    assert on_pole.sum() >= 5
    assert np.array_equal(marked, on_pole)


def test_two_poles_and_a_batch():
    scans = np.stack([room_scan([(4.5, 3.5, 0.1), (1.0, 1.0, 0.15)]), room_scan([])])
    marked = small_object_beams(scans, EXACT)
    expected = beams_on(scans[0], EXACT, (4.5, 3.5), 0.1) | beams_on(scans[0], EXACT, (1, 1), 0.15)
    assert np.array_equal(marked[0], expected) and not marked[1].any()


def test_a_pole_wider_than_the_rule_is_not_small():
    scan = room_scan([(4.5, 3.5, 0.4)])
    assert not small_object_beams(scan, EXACT, SmallObjectRule(max_width=0.6)).any()
    assert small_object_beams(scan, EXACT, SmallObjectRule(max_width=1.0)).any()


def test_dropped_beams_do_not_split_a_pole_and_are_never_marked():
    scan = room_scan([(4.5, 3.5, 0.2)])
    on_pole = np.flatnonzero(beams_on(scan, EXACT, (4.5, 3.5), 0.2))
    dropped = scan.copy()
    dropped[on_pole[len(on_pole) // 2]] = 0.0
    marked = small_object_beams(dropped, EXACT)
    assert not marked[on_pole[len(on_pole) // 2]]
    assert marked[on_pole].sum() == len(on_pole) - 1


def test_a_pole_across_the_wrap_around_of_a_full_circle():
    # The beam index wraps behind the robot (angle -pi = pi): put the pole there.
    scan = room_scan([(1.6, 2.0, 0.1)], yaw=0.35)
    on_pole = beams_on(scan, EXACT, (1.6, 2.0), 0.1, yaw=0.35)
    assert on_pole[0] and on_pole[-1], "the test pole should straddle the first and last beam"
    assert np.array_equal(
        small_object_beams(
            scan,
            EXACT,
        ),
        on_pole,
    )


def test_partial_field_of_view():
    front = LidarConfig(num_beams=360, fov_deg=180.0, range_noise_std=0.0, dropout_probability=0.0)
    scan = room_scan([(4.5, 3.5, 0.1)], lidar=front)
    assert np.array_equal(small_object_beams(scan, front), beams_on(scan, front, (4.5, 3.5), 0.1))


def test_weights_and_errors():
    scan = room_scan([(4.5, 3.5, 0.1)])
    weights = small_object_weights(scan, EXACT, 20.0)
    assert weights.dtype == np.float32
    assert np.array_equal(weights == 20.0, small_object_beams(scan, EXACT))
    with pytest.raises(ValueError, match=r"\(N, 1080\)"):
        small_object_beams(scan[:100], EXACT)
    with pytest.raises(ValueError, match="max_width"):
        SmallObjectRule(max_width=0.0)
