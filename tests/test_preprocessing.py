"""Ranges -> occupancy image: exact pixel placement, dropped beams, several sensors, batching.

Pure numpy. Synthetic scans are computed from geometry here (a wall, a rectangular room), so the
expected pixels follow from the documented convention ``row = floor(size/2 - x/res)``,
``col = floor(size/2 - y/res)`` and not from the code under test. Distances are chosen mid-pixel
where an exact pixel is asserted: a point on a pixel edge may fall either side by rounding.
"""

from __future__ import annotations

import ast
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from lidar_nav_envs import preprocessing
from lidar_nav_envs.geometry import Primitives, signed_distances
from lidar_nav_envs.preprocessing import (
    OccupancyImageConfig,
    occupancy_image_of_sensors,
    occupancy_images,
    scan_end_points,
)
from lidar_nav_envs.sensor import INVALID_RANGE, LidarConfig

RES = 0.0625  # default resolution: 20 m / 320 px
ROOM = (-2.6, -3.3, 4.1, 1.7)  # x_min, y_min, x_max, y_max around the robot; walls mid-pixel


def lidar(num_beams: int, fov_deg: float = 360.0, **kwargs) -> LidarConfig:
    return LidarConfig(
        num_beams=num_beams,
        fov_deg=fov_deg,
        range_noise_std=0.0,
        dropout_probability=0.0,
        **kwargs,
    )


FOUR = lidar(4)  # beams at -pi (back), -pi/2 (right), 0 (front), +pi/2 (left)
BACK, RIGHT, FRONT, LEFT = range(4)


def one_beam(beam: int, distance: float, sensor: LidarConfig = FOUR) -> np.ndarray:
    ranges = np.full(sensor.num_beams, INVALID_RANGE)
    ranges[beam] = distance
    return ranges


def occupied(image: np.ndarray) -> list[tuple[int, int]]:
    return [(int(r), int(c)) for r, c in zip(*np.nonzero(image), strict=True)]


def room_ranges(sensor: LidarConfig, bounds=ROOM) -> np.ndarray:
    """Exact ranges from the sensor's mount to the inside of an axis-aligned rectangle."""
    x0, y0, x1, y1 = bounds
    dx, dy = np.cos(sensor.beam_angles), np.sin(sensor.beam_angles)
    px, py = sensor.mount_x, sensor.mount_y
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(dx > 0, (x1 - px) / dx, np.where(dx < 0, (x0 - px) / dx, np.inf))
        ty = np.where(dy > 0, (y1 - py) / dy, np.where(dy < 0, (y0 - py) / dy, np.inf))
    return np.minimum(tx, ty).astype(np.float32)  # float32, like the sensor


def pixel_centres(image: np.ndarray, config=preprocessing.DEFAULT_IMAGE_CONFIG) -> np.ndarray:
    """Robot-frame centres ``(x, y)`` of the occupied pixels (inverse of the convention)."""
    rows, cols = np.nonzero(image)
    half, res = config.size / 2, config.resolution
    return np.column_stack([(half - rows - 0.5) * res, (half - cols - 0.5) * res])


def distance_to_room_walls(points: np.ndarray, bounds=ROOM) -> np.ndarray:
    x0, y0, x1, y1 = bounds
    box = [[(x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2, 0.0]]
    return np.abs(signed_distances(points, Primitives(box, np.empty((0, 3))))[:, 0])


def dilate(image: np.ndarray) -> np.ndarray:
    """Occupied or 8-adjacent to an occupied pixel."""
    padded = np.pad(image, 1)
    out = np.zeros_like(image)
    n, m = image.shape
    for dr in range(3):
        for dc in range(3):
            out |= padded[dr : dr + n, dc : dc + m]
    return out


# --- the configuration ----------------------------------------------------------------------


def test_default_config_is_the_papers_image():
    config = OccupancyImageConfig()
    assert (config.size, config.extent, config.max_range) == (320, 20.0, 10.0)
    assert config.resolution == RES
    assert config.shape == (320, 320)
    assert OccupancyImageConfig(size=64, extent=8.0).resolution == 0.125


@pytest.mark.parametrize(
    ("kwargs", "error", "field"),
    [
        ({"size": 0}, ValueError, "OccupancyImageConfig.size"),
        ({"size": 32.0}, TypeError, "OccupancyImageConfig.size"),
        ({"extent": 0.0}, ValueError, "OccupancyImageConfig.extent"),
        ({"extent": math.nan}, ValueError, "OccupancyImageConfig.extent"),
        ({"max_range": -1.0}, ValueError, "OccupancyImageConfig.max_range"),
    ],
)
def test_config_validation_names_the_field(kwargs, error, field):
    with pytest.raises(error, match=field):
        OccupancyImageConfig(**kwargs)


# --- exact placement and orientation ----------------------------------------------------------


def test_beam_straight_ahead_lands_in_the_exact_pixel():
    image = occupancy_images(one_beam(FRONT, 2.0), FOUR)
    assert image.shape == (320, 320)
    assert image.dtype == np.bool_
    assert occupied(image) == [(160 - 32, 160)]


# The robot centre is a pixel corner: a point on an axis (cos or sin of the beam angle ~1e-16)
# lies on a pixel edge, where either neighbour (159 or 160) is right.
EDGE = {159, 160}


@pytest.mark.parametrize(
    ("beam", "rows", "cols"),
    [
        (FRONT, {127}, EDGE),  # x = +2.03: row floor(160 - 32.48), above the centre
        (LEFT, EDGE, {127}),  # y = +2.03: column floor(160 - 32.48), left of the centre
        (BACK, {192}, EDGE),  # x = -2.03: row floor(160 + 32.48), below
        (RIGHT, EDGE, {192}),  # y = -2.03: right
    ],
)
def test_forward_is_up_and_left_is_left(beam, rows, cols):
    [(row, col)] = occupied(occupancy_images(one_beam(beam, 2.03), FOUR))
    assert row in rows
    assert col in cols


def test_front_sensor_draws_above_the_robot_and_symmetric():
    front = lidar(90, fov_deg=90.0)  # an even count: beams symmetric about the forward axis
    image = occupancy_images(np.full(90, 4.0), front)
    rows, _ = np.nonzero(image)
    # x = 4 cos(a) in [2.83, 4) for |a| <= 45 deg: rows between 160 - 64 and 160 - 45.25.
    assert rows.min() == 96
    assert rows.max() == math.floor(160 - 4 * math.cos(math.pi / 4) / RES) == 114
    # Mirrored left-right about the image's centre line (column c <-> 319 - c).
    np.testing.assert_array_equal(image, image[:, ::-1])
    assert image[:, :160].sum() > 40


def test_mounting_pose_moves_the_end_point():
    # At (0.53, 0.28), yawed +90 deg: its forward beam points to the robot's left.
    sensor = lidar(4, mount_x=0.53, mount_y=0.28, mount_yaw_deg=90.0)
    image = occupancy_images(one_beam(FRONT, 1.03, sensor), sensor)
    # x = 0.53 -> row floor(160 - 8.48) = 151; y = 0.28 + 1.03 -> col floor(160 - 20.96) = 139.
    assert occupied(image) == [(151, 139)]


def test_configurable_size_and_extent():
    config = OccupancyImageConfig(size=64, extent=8.0)  # 0.125 m per pixel, +-4 m
    image = occupancy_images(one_beam(FRONT, 2.03), FOUR, config)
    assert image.shape == (64, 64)
    assert occupied(image) == [(math.floor(32 - 2.03 / 0.125), 32)] == [(15, 32)]
    [(row, col)] = occupied(occupancy_images(one_beam(LEFT, 3.9), FOUR, config))
    assert (row in {31, 32}, col) == (True, 0)  # y = 3.9 -> col floor(32 - 31.2); x on an edge
    # 5 m is within max_range (10 m) but outside the 8 m square: dropped.
    assert not occupancy_images(one_beam(FRONT, 5.0), FOUR, config).any()


def test_image_edges_follow_the_half_open_pixel_rule():
    # x = 10 m exactly: row floor(160 - 160) = 0, kept; x = -10 m: row 320, outside.
    assert occupied(occupancy_images(one_beam(FRONT, 10.0), FOUR)) == [(0, 160)]
    assert not occupancy_images(one_beam(BACK, 10.0), FOUR).any()
    # Just beyond the edges (fractional row or column in (-1, 0) or >= 320): dropped, not
    # truncated into row/column 0 nor wrapped around by a negative index.
    far = OccupancyImageConfig(max_range=11.0)
    for beam in (FRONT, LEFT, BACK, RIGHT):
        assert not occupancy_images(one_beam(beam, 10.03), FOUR, far).any(), beam
    assert occupancy_images(one_beam(FRONT, 9.97), FOUR, far).sum() == 1


# --- dropped beams -------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [INVALID_RANGE, -1.0, math.nan, math.inf, -math.inf, 10.0001, 1e30])
def test_invalid_nonfinite_and_too_far_beams_are_dropped(bad):
    ranges = np.array([bad, bad, 2.03, bad])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning from NaN or inf either
        image = occupancy_images(ranges, FOUR)
    assert occupied(image) == [(127, 160)]


def test_max_range_of_the_config_drops_far_beams():
    config = OccupancyImageConfig(max_range=5.0)
    ranges = np.array([4.53, 5.5, 4.97, 6.0])  # back, right, front, left
    # back: x = -4.53 -> row floor(160 + 72.48) = 232; front: x = 4.97 -> row floor(80.48).
    assert set(occupied(occupancy_images(ranges, FOUR, config))) == {(232, 160), (80, 160)}


def test_reconstructed_float64_ranges_with_garbage_go_through_the_same_function():
    sensor = lidar(1080)
    scan = room_ranges(sensor)
    decoded = scan.astype(np.float64)
    rng = np.random.default_rng(3)
    garbage = rng.choice(1080, size=100, replace=False)
    decoded[garbage] = rng.choice([-0.3, 0.0, 12.0, np.nan], size=100)
    expected_scan = scan.copy()
    expected_scan[garbage] = INVALID_RANGE
    np.testing.assert_array_equal(
        occupancy_images(decoded, sensor), occupancy_images(expected_scan, sensor)
    )


# --- geometry of whole scans -----------------------------------------------------------------


def test_straight_wall_fills_exactly_one_row():
    # A wall across the robot's front at x = 3.03 m (mid-pixel: at x = 3.0 m, exactly on a pixel
    # edge, float32 ranges 3/cos(a) scatter over rows 111 and 112). Beams within 60 deg see it.
    sensor = lidar(1080)
    angles = sensor.beam_angles
    sees_wall = np.abs(np.arange(1080) - 540) < 180  # |a| < 60 deg, by beam index
    for dtype in (np.float32, np.float64):
        ranges = np.where(sees_wall, 3.03 / np.cos(angles), INVALID_RANGE).astype(dtype)
        rows, cols = np.nonzero(occupancy_images(ranges, sensor))
        assert set(rows.tolist()) == {math.floor(160 - 3.03 / RES)} == {111}
        # Columns span the wall's ends; for |y| <= 3.03 m (|a| <= 45 deg) the points lie closer
        # than a pixel apart, so every column in between is filled.
        y_end = 3.03 * math.tan(angles[sees_wall].max())
        assert cols.min() == math.floor(160 - y_end / RES)
        assert cols.max() == math.floor(160 + y_end / RES)
        assert set(range(math.floor(160 - 3.03 / RES), math.floor(160 + 3.03 / RES) + 1)) <= set(
            cols.tolist()
        )


def test_room_image_lies_on_the_walls():
    sensor = lidar(1080)
    image = occupancy_images(room_ranges(sensor), sensor)
    assert image.sum() > 300
    # Every occupied pixel's centre is within half a pixel diagonal of the exact boundary.
    assert distance_to_room_walls(pixel_centres(image)).max() <= RES / math.sqrt(2) + 1e-9


def test_resolution_invariance_360_vs_1080_beams():
    # One room seen with 360 and 1080 beams. The coarse sensor is yawed by half a degree so that
    # no beam is shared. Both images sample the same wall lines, the coarse one with gaps of at
    # most one pixel here (beams 1 deg apart, walls at most 5.3 m away: <= 0.09 m + grazing).
    # Criterion: nearly every occupied pixel of either image is occupied or 8-adjacent to an
    # occupied pixel of the other (>= 98 %; here in fact 100 %), and the denser scan fills at
    # least as many pixels.
    coarse = lidar(360, mount_yaw_deg=0.5)
    fine = lidar(1080)
    a = occupancy_images(room_ranges(coarse), coarse)
    b = occupancy_images(room_ranges(fine), fine)
    assert a.sum() > 250
    assert b.sum() >= a.sum()
    assert (a & dilate(b)).sum() / a.sum() >= 0.98
    assert (b & dilate(a)).sum() / b.sum() >= 0.98
    # Not just nearby: the pixel sets mostly coincide.
    assert (a & b).sum() / a.sum() >= 0.9


# --- several sensors, out= and batches -------------------------------------------------------

FRONT_180 = lidar(360, fov_deg=180.0, mount_x=0.1)
REAR_180 = lidar(200, fov_deg=180.0, mount_x=-0.1, mount_yaw_deg=180.0)


def test_two_sensors_draw_the_union_into_one_image():
    front_ranges, rear_ranges = room_ranges(FRONT_180), room_ranges(REAR_180)
    front = occupancy_images(front_ranges, FRONT_180)
    rear = occupancy_images(rear_ranges, REAR_180)
    both = occupancy_image_of_sensors([(front_ranges, FRONT_180), (rear_ranges, REAR_180)])
    np.testing.assert_array_equal(both, front | rear)
    # The two halves differ (front above, rear below the centre) and both lie on the walls: the
    # mounting offsets are honoured (ignoring 0.1 m would put points 1.6 pixels off the walls).
    assert front[:150].sum() > 100 and front[170:].sum() == 0
    assert rear[170:].sum() > 100 and rear[:150].sum() == 0
    assert distance_to_room_walls(pixel_centres(both)).max() <= RES / math.sqrt(2) + 1e-9

    out = np.zeros((320, 320), dtype=bool)
    returned = occupancy_images(front_ranges, FRONT_180, out=out)
    assert returned is out
    occupancy_images(rear_ranges, REAR_180, out=out)
    np.testing.assert_array_equal(out, both)


def test_out_is_or_ed_into_not_cleared():
    out = np.zeros((320, 320), dtype=bool)
    out[5, 7] = True
    occupancy_images(one_beam(FRONT, 2.03), FOUR, out=out)
    assert set(occupied(out)) == {(5, 7), (127, 160)}


def test_out_may_be_a_non_contiguous_view():
    storage = np.zeros((640, 320), dtype=bool)
    view = storage[::2]
    occupancy_images(one_beam(LEFT, 2.03), FOUR, out=view)
    assert occupied(view) == [(160, 127)]
    assert occupied(storage) == [(320, 127)]


def test_bad_out_is_rejected():
    with pytest.raises(ValueError, match=r"\(2, 320, 320\)"):
        occupancy_images(np.ones((2, 4)), FOUR, out=np.zeros((320, 320), dtype=bool))
    with pytest.raises(TypeError, match="uint8"):
        occupancy_images(np.ones(4), FOUR, out=np.zeros((320, 320), dtype=np.float32))


def test_uint8_out_gets_255():
    ranges = np.array([2.0, 0.0, 0.0, 0.0])  # the first beam points backwards (-pi)
    image = occupancy_images(ranges, FOUR, out=np.zeros((320, 320), dtype=np.uint8))
    assert image.dtype == np.uint8 and set(np.unique(image)) == {0, 255}
    np.testing.assert_array_equal(image == 255, occupancy_images(ranges, FOUR))


def test_batched_equals_unbatched_stacked():
    sensor = lidar(1080)
    rng = np.random.default_rng(0)
    scans = rng.uniform(0.05, 11.0, size=(7, 1080)).astype(np.float32)
    scans[rng.random(scans.shape) < 0.1] = INVALID_RANGE
    scans[rng.random(scans.shape) < 0.02] = np.nan
    batched = occupancy_images(scans, sensor)
    assert batched.shape == (7, 320, 320)
    stacked = np.stack([occupancy_images(scan, sensor) for scan in scans])
    np.testing.assert_array_equal(batched, stacked)
    assert 5000 < batched.sum() < 7 * 1080  # points drawn, not all in distinct pixels
    assert occupancy_images(np.empty((0, 1080)), sensor).shape == (0, 320, 320)


def test_batched_several_sensors():
    rng = np.random.default_rng(1)
    front = rng.uniform(0.1, 9.0, size=(3, 360))
    rear = rng.uniform(0.1, 9.0, size=(3, 200))
    images = occupancy_image_of_sensors([(front, FRONT_180), (rear, REAR_180)])
    for k in range(3):
        expected = occupancy_images(front[k], FRONT_180) | occupancy_images(rear[k], REAR_180)
        np.testing.assert_array_equal(images[k], expected)
    with pytest.raises(ValueError, match="batch shape"):
        occupancy_image_of_sensors([(front, FRONT_180), (rear[:2], REAR_180)])
    with pytest.raises(ValueError, match="at least one"):
        occupancy_image_of_sensors([])


def test_wrong_beam_count_names_both_numbers():
    with pytest.raises(ValueError, match=r"1079.*1080"):
        occupancy_images(np.ones(1079), lidar(1080))
    with pytest.raises(ValueError, match=r"200.*360"):
        occupancy_image_of_sensors([(np.ones(200), FRONT_180)])
    with pytest.raises(ValueError, match=r"3.*num_beams=4"):
        scan_end_points(np.ones(3), FOUR)


# --- end points -----------------------------------------------------------------------------


def test_scan_end_points_in_the_robot_frame():
    sensor = lidar(4, mount_x=0.5, mount_y=-0.25)
    points, valid = scan_end_points([1.0, 0.0, 2.0, np.nan], sensor)
    assert valid.tolist() == [True, False, True, False]
    np.testing.assert_allclose(points[0], [-0.5, -0.25], atol=1e-12)  # backwards
    np.testing.assert_allclose(points[2], [2.5, -0.25], atol=1e-12)  # forwards
    assert np.isnan(points[[1, 3]]).all()
    batch, batch_valid = scan_end_points(np.full((2, 3, 4), 1.0), sensor, max_range=0.5)
    assert batch.shape == (2, 3, 4, 2) and batch_valid.shape == (2, 3, 4)
    assert not batch_valid.any()


def test_end_points_and_image_agree():
    sensor = lidar(360, fov_deg=270.0, mount_x=0.2, mount_y=-0.1, mount_yaw_deg=30.0)
    ranges = room_ranges(sensor)
    points, valid = scan_end_points(ranges, sensor)
    rows = np.floor(160 - points[valid, 0] / RES).astype(int)
    cols = np.floor(160 - points[valid, 1] / RES).astype(int)
    expected = np.zeros((320, 320), dtype=bool)
    expected[rows, cols] = True
    np.testing.assert_array_equal(occupancy_images(ranges, sensor), expected)


# --- dependencies ---------------------------------------------------------------------------


def test_module_imports_only_numpy_and_the_core():
    tree = ast.parse(Path(preprocessing.__file__).read_text())
    imported = {
        alias.name
        for node in ast.walk(tree)
        if isinstance(node, ast.Import)
        for alias in node.names
    }
    imported |= {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    internal = {name for name in imported if name and name.startswith("lidar_nav_envs")}
    assert internal == {
        "lidar_nav_envs._optional",
        "lidar_nav_envs._validation",
        "lidar_nav_envs.sensor",
    }
    assert not {"torch", "pybullet"} & {name.split(".")[0] for name in imported if name}


def test_import_pulls_in_neither_torch_nor_pybullet():
    code = (
        "import sys, lidar_nav_envs.preprocessing; "
        "print(sorted(m for m in ('torch', 'pybullet') if m in sys.modules))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    assert result.stdout.strip() == "[]"


@pytest.mark.parametrize("dtype", [np.bool_, np.uint8])
@pytest.mark.parametrize("mount", [(0.0, 0.0), (3.5, -2.0)])  # off-centre: points leave the image
def test_compiled_drawing_equals_numpy_reference(dtype, mount):
    pytest.importorskip("numba")
    from lidar_nav_envs.preprocessing import _draw_with_numpy

    sensor = lidar(1080, mount_x=mount[0], mount_y=mount[1])
    config = OccupancyImageConfig()
    rng = np.random.default_rng(5)
    scans = rng.uniform(-1.0, 11.0, size=(6, 1080)).astype(np.float32)
    scans[rng.random(scans.shape) < 0.05] = np.nan
    scans[rng.random(scans.shape) < 0.02] = np.inf
    scans[:, ::97] = config.max_range  # exactly at the range limit: drawn
    compiled = occupancy_images(scans, sensor, config, out=np.zeros((6, 320, 320), dtype))
    reference = np.zeros_like(compiled)
    _draw_with_numpy(scans, sensor, config, reference)
    assert compiled.any()
    np.testing.assert_array_equal(compiled, reference)
    # A non-contiguous out (every other image of a larger stack) keeps what it held.
    stack = np.zeros((12, 320, 320), dtype)
    stack[1::2, 0, 0] = True
    occupancy_images(scans, sensor, config, out=stack[1::2])
    expected = reference.copy()
    expected[:, 0, 0] = True
    np.testing.assert_array_equal(stack[1::2], expected)
    assert not stack[0::2].any()


@pytest.mark.parametrize("fov", [360.0, 180.0])
def test_compiled_fill_equals_numpy_reference(fov, monkeypatch):
    pytest.importorskip("numba")
    from lidar_nav_envs import preprocessing as module

    sensor = LidarConfig(num_beams=200, fov_deg=fov)
    rng = np.random.default_rng(9)
    scans = rng.uniform(0.1, 9.0, size=(30, 200)).astype(np.float32)
    scans[rng.random(scans.shape) < 0.4] = 0.0
    scans[3] = 0.0  # no valid beam at all
    scans[4, :-1] = 0.0  # a single valid beam at the end (wraps around for 360 deg)
    scans[5, rng.random(200) < 0.1] = np.nan
    compiled = module.fill_invalid_ranges(scans, sensor)
    monkeypatch.setattr(module, "compiled_kernels", lambda: None)
    reference = module.fill_invalid_ranges(scans, sensor)
    np.testing.assert_array_equal(compiled, reference)
