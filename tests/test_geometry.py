"""Exact 2D geometry: ray casts, signed distances, inflation, with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidar_nav_envs.geometry import (
    NO_HIT,
    Grid,
    Primitives,
    clearance,
    connected_to,
    inflate,
    ray_cast,
    signed_distance_to,
    signed_distances,
    to_robot_frame,
    to_world_frame,
    within_distance,
)

SQUARE = np.array([[0.0, 0.0, 1.0, 0.5, 0.0]])  # 2 m x 1 m box at the origin
ROTATED = np.array([[0.0, 0.0, 0.5, 0.5, math.pi / 4]])
CIRCLE = np.array([[0.0, 0.0, 0.5]])


def cast_one(origin, angle, primitives, max_distance=100.0):
    d, i = ray_cast(
        np.array(origin), np.array([[math.cos(angle), math.sin(angle)]]), primitives, max_distance
    )
    return d[0], i[0]


def test_ray_hits_box_faces_and_corner():
    box = Primitives(SQUARE, np.zeros((0, 3)))
    assert cast_one((-3.0, 0.0), 0.0, box) == pytest.approx((2.0, 0))
    assert cast_one((0.0, 2.0), -math.pi / 2, box)[0] == pytest.approx(1.5)
    diamond = Primitives(ROTATED, np.zeros((0, 3)))
    # A rotated square's vertex points along +x at sqrt(2)/2.
    assert cast_one((3.0, 0.0), math.pi, diamond)[0] == pytest.approx(3.0 - math.sqrt(0.5))


def test_ray_hits_circle_and_misses():
    circle = Primitives(np.zeros((0, 5)), CIRCLE)
    assert cast_one((-2.0, 0.0), 0.0, circle) == pytest.approx((1.5, 0))
    # Tangent offset: y = 0.3 -> chord entry at x = -0.4.
    assert cast_one((-2.0, 0.3), 0.0, circle)[0] == pytest.approx(2.0 - 0.4)
    d, i = cast_one((-2.0, 0.6), 0.0, circle)
    assert d == math.inf and i == NO_HIT
    d, i = cast_one((-2.0, 0.0), math.pi, circle)  # pointing away
    assert d == math.inf and i == NO_HIT


def test_ray_max_distance_and_inside_start():
    circle = Primitives(np.zeros((0, 5)), CIRCLE)
    d, i = cast_one((-2.0, 0.0), 0.0, circle, max_distance=1.4)
    assert d == math.inf and i == NO_HIT
    assert cast_one((0.1, 0.0), 0.0, circle) == (0.0, 0)  # starts inside
    box = Primitives(SQUARE, np.zeros((0, 3)))
    assert cast_one((0.2, 0.1), 1.0, box) == (0.0, 0)


def test_ray_axis_parallel_outside_slab_misses():
    box = Primitives(SQUARE, np.zeros((0, 3)))
    d, _ = cast_one((-3.0, 0.6), 0.0, box)  # parallel to the box, just above it
    assert d == math.inf


def test_first_hit_is_nearest_primitive_with_index():
    prims = Primitives(np.array([[5.0, 0.0, 0.5, 0.5, 0.0]]), np.array([[2.0, 0.0, 0.25]]))
    d, i = cast_one((0.0, 0.0), 0.0, prims)
    assert d == pytest.approx(1.75) and i == 1  # circle index follows the boxes


def test_signed_distances_box_and_circle():
    prims = Primitives(SQUARE, np.array([[5.0, 0.0, 0.5]]))
    sd = signed_distances(np.array([[2.0, 0.0], [0.0, 0.0], [2.0, 1.5], [5.0, 2.0]]), prims)
    assert sd[0, 0] == pytest.approx(1.0)
    assert sd[1, 0] == pytest.approx(-0.5)  # inside: distance to the nearest face
    assert sd[2, 0] == pytest.approx(math.hypot(1.0, 1.0))  # beyond a corner
    assert sd[3, 1] == pytest.approx(1.5)
    for k, point in enumerate([[2.0, 0.0], [0.0, 0.0], [2.0, 1.5], [5.0, 2.0]]):
        for j in range(2):
            assert signed_distance_to(np.array(point), prims, j) == pytest.approx(sd[k, j])
    assert clearance(np.array([[2.0, 0.0]]), prims)[0] == pytest.approx(1.0)


def test_inflate_is_the_exact_minkowski_sum():
    rng = np.random.default_rng(0)
    boxes = np.array([[0.0, 0.0, 1.0, 0.2, 0.3], [3.0, 1.0, 0.4, 0.4, 1.1]])
    circles = np.array([[-2.0, 2.0, 0.3]])
    prims = Primitives(boxes, circles)
    margins = np.array([0.2, 0.1, 0.25])
    inflated = inflate(prims, margins)
    points = rng.uniform(-4.0, 5.0, size=(20000, 2))
    # Inside the inflated set iff within `margin` of the original primitive.
    sd = signed_distances(points, prims)
    expected = np.any(sd <= margins[None, :], axis=1)
    got = clearance(points, inflated.primitives) <= 0.0
    boundary = np.abs(sd - margins[None, :]).min(axis=1) < 1e-9
    assert np.array_equal(expected[~boundary], got[~boundary])
    assert set(inflated.source.tolist()) == {0, 1, 2}


def test_inflate_zero_margin_keeps_primitives():
    prims = Primitives(SQUARE, CIRCLE)
    inflated = inflate(prims, 0.0)
    assert inflated.primitives == prims


def test_frames_round_trip_and_axes():
    pose = np.array([1.0, 2.0, math.pi / 2])
    # Forward (+x robot) is world +y when yaw = 90 deg; left (+y robot) is world -x.
    assert to_world_frame(pose, [1.0, 0.0]) == pytest.approx([1.0, 3.0])
    assert to_world_frame(pose, [0.0, 1.0]) == pytest.approx([0.0, 2.0])
    points = np.random.default_rng(1).normal(size=(10, 2))
    assert to_robot_frame(pose, to_world_frame(pose, points)) == pytest.approx(points)


@pytest.mark.parametrize("compiled", [True, False])
def test_within_distance_matches_brute_force(compiled, monkeypatch):
    from lidar_nav_envs import geometry

    if not compiled:
        monkeypatch.setattr(geometry, "compiled_kernels", lambda: None)
    prims = Primitives(
        np.array([[1.0, 1.0, 0.8, 0.1, 0.4], [3.5, 0.5, 0.2, 0.3, -1.0]]),
        np.array([[3.0, 2.0, 0.3], [0.2, 2.9, 0.15]]),
    )
    grid = Grid.covering((0.0, 0.0, 4.0, 3.0), 0.1)
    mask = within_distance(grid, prims, 0.25)
    brute = (clearance(grid.centres(), prims) < 0.25).reshape(grid.nx, grid.ny)
    assert np.array_equal(mask, brute)


def test_grid_centres_of_a_mask_are_the_masked_rows_of_all_centres():
    grid = Grid.covering((-1.0, 0.5, 2.0, 2.0), 0.25)
    mask = np.random.default_rng(0).random((grid.nx, grid.ny)) < 0.3
    everything = grid.centres()
    assert everything.shape == (grid.nx * grid.ny, 2)
    assert everything[1].tolist() == [-1.0 + 0.125, 0.5 + 0.375]  # row-major (i, j)
    np.testing.assert_array_equal(grid.centres(mask), everything[mask.ravel()])


def test_connected_to_respects_walls():
    free = np.ones((5, 7), dtype=bool)
    free[:, 3] = False  # a full wall splits the grid
    seeds = np.zeros_like(free)
    seeds[0, 0] = True
    region = connected_to(free, seeds)
    assert region[:, :3].all() and not region[:, 3:].any()


@pytest.mark.parametrize("fov", [360.0, 270.0])
def test_compiled_kernel_matches_numpy_reference(fov):
    """The culled fan kernel (360 deg) and the brute-force kernel agree with numpy exactly."""
    from lidar_nav_envs._optional import compiled_kernels

    if compiled_kernels() is None:
        pytest.skip("numba not installed or disabled")
    from lidar_nav_envs.sensor import LidarConfig
    from lidar_nav_envs.sim.analytic import AnalyticBackend
    from lidar_nav_envs.worlds import ClutteredRoomConfig

    lidar = LidarConfig(fov_deg=fov, mount_yaw_deg=10.0)
    compiled, reference = AnalyticBackend(use_numba=True), AnalyticBackend(use_numba=False)
    rng = np.random.default_rng(0)
    for seed in range(20):
        world = ClutteredRoomConfig().generate(np.random.default_rng(seed))
        space = inflate(world.obstacles, 0.18).primitives
        for backend in (compiled, reference):
            backend.load(world.obstacles, space)
        assert compiled.compiled and not reference.compiled
        # Origins anywhere, including inside obstacles and outside the room.
        origin = rng.uniform(-1.0, 8.0, size=2)
        yaw = rng.uniform(-4.0, 4.0)
        a = compiled.cast_scan(origin, yaw, lidar)
        b = reference.cast_scan(origin, yaw, lidar)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
        end = origin + rng.uniform(-2, 2, size=2)
        assert compiled.cast_path(origin, end) == pytest.approx(reference.cast_path(origin, end))


def test_vectorised_fan_kernel_is_the_brute_force_kernel_on_grazing_and_parallel_beams():
    """The fan kernel's branch-free loops give the brute-force kernel's distances and indices
    bit for bit, also where a beam is exactly parallel to a box side (a zero direction
    component) and starts on that side's line, where a division by zero is computed and must not
    be used, and where the beams' span wraps past the last beam."""
    from lidar_nav_envs._optional import compiled_kernels

    kernels = compiled_kernels()
    if kernels is None:
        pytest.skip("numba not installed or disabled")
    num_beams = 8  # 45 degrees apart: beams 0, 2, 4, 6 have an exactly zero component at yaw 0
    angles = np.arange(num_beams) * (2 * np.pi / num_beams) - np.pi
    beams = np.column_stack([np.cos(angles), np.sin(angles)])
    beams[np.abs(beams) < 1e-12] = 0.0
    boxes = np.array([[2.0, 0.0, 1.0, 0.5, 0.0], [-2.0, 1.0, 0.5, 0.5, 0.0]])
    circles = np.array([[0.0, -2.0, 0.3]])
    box_cos, box_sin = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
    # on the first box's upper side's line, on the second box's corner's lines, inside, outside
    origins = [(0.0, 0.5), (-1.5, 1.5), (2.0, 0.0), (0.0, 0.0), (-3.0, -0.5), (1.0, 0.5)]
    for x, y in origins:
        for yaw in (0.0, np.pi / 2, np.pi, -np.pi / 2, 0.3):
            c, s = math.cos(yaw), math.sin(yaw)
            world = np.column_stack(
                [beams[:, 0] * c - beams[:, 1] * s, beams[:, 0] * s + beams[:, 1] * c]
            )
            fan_d, fan_i = np.empty(num_beams), np.empty(num_beams, dtype=np.int64)
            kernels.cast_fan(
                x, y, yaw, beams, -np.pi, 2 * np.pi / num_beams, boxes, box_cos, box_sin,
                circles, 10.0, fan_d, fan_i,
            )  # fmt: skip
            ray_d, ray_i = np.empty(num_beams), np.empty(num_beams, dtype=np.int64)
            kernels.cast_rays(x, y, world, boxes, box_cos, box_sin, circles, 10.0, ray_d, ray_i)
            np.testing.assert_array_equal(fan_d, ray_d)
            np.testing.assert_array_equal(fan_i, ray_i)
            reference_d, reference_i = ray_cast(
                np.array([x, y]), world, Primitives(boxes, circles), 10.0
            )
            np.testing.assert_allclose(fan_d, reference_d, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(fan_i, reference_i)


def test_point_clearance_matches_the_array_form():
    from lidar_nav_envs.geometry import clearance_arrays, point_clearance

    rng = np.random.default_rng(4)
    boxes = np.column_stack(
        [rng.uniform(0, 5, (6, 2)), rng.uniform(0.05, 1, (6, 2)), rng.uniform(-3, 3, 6)]
    )
    circles = np.column_stack([rng.uniform(0, 5, (4, 2)), rng.uniform(0.05, 0.5, 4)])
    for point in rng.uniform(-1, 6, (200, 2)):
        assert point_clearance(point, boxes, circles) == pytest.approx(
            clearance_arrays(point, boxes, circles)[0], abs=1e-12
        )
    assert point_clearance(np.zeros(2), np.zeros((0, 5)), np.zeros((0, 3))) == np.inf


def test_compiled_inflation_and_flood_fill_match_the_numpy_references(monkeypatch):
    """The configuration space and the reachable cells of a reset are the same numbers with
    and without numba."""
    from lidar_nav_envs import geometry
    from lidar_nav_envs._optional import compiled_kernels
    from lidar_nav_envs.geometry import connected_cells
    from lidar_nav_envs.worlds import ClutteredRoomConfig

    if compiled_kernels() is None:
        pytest.skip("numba not installed or disabled")
    worlds = [ClutteredRoomConfig().generate(np.random.default_rng(seed)) for seed in range(30)]
    margins = [
        np.random.default_rng(seed).uniform(0.0, 0.3, len(w.obstacles))
        for seed, w in enumerate(worlds)
    ]
    for margin in margins:
        margin[::3] = 0.0  # boxes and circles without a margin too
    grid = Grid.covering((0.0, 0.0, 10.0, 10.0), 0.1)
    masks = [~within_distance(grid, w.obstacles, 0.23) for w in worlds]
    seeds = [
        free & within_distance(grid, w.obstacles.subset([w.target]), 0.33)
        for free, w in zip(masks, worlds, strict=True)
    ]

    def run():
        inflated = [inflate(w.obstacles, m) for w, m in zip(worlds, margins, strict=True)]
        cells = [connected_cells(f, s) for f, s in zip(masks, seeds, strict=True)]
        return inflated, cells

    compiled = run()
    monkeypatch.setattr(geometry, "compiled_kernels", lambda: None)
    reference = run()
    for a, b in zip(compiled[0], reference[0], strict=True):
        assert a.primitives == b.primitives
        np.testing.assert_array_equal(a.source, b.source)
    for a, b in zip(compiled[1], reference[1], strict=True):
        np.testing.assert_array_equal(a, b)
    assert any(len(c) for c in reference[1])
