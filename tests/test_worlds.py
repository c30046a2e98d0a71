"""Room generators: the paper's distributions, validity, and clear configuration errors."""

from __future__ import annotations

import numpy as np
import pytest

from lidar_nav_envs.geometry import clearance, signed_distances
from lidar_nav_envs.seeds import uniform
from lidar_nav_envs.task import TaskConfig, sample_start_pose, target_gap
from lidar_nav_envs.worlds import (
    ClutteredRoomConfig,
    SimpleRoomConfig,
    WorldGenerationError,
    rectangular_walls,
)


def test_simple_rooms_follow_the_paper():
    config = SimpleRoomConfig()
    sizes = []
    for seed in range(200):
        world = config.generate(np.random.default_rng(seed))
        sizes.append(world.size)
        assert len(world.obstacles) == 5 and world.obstacles.num_circles == 1
        x, y, radius = world.obstacles.circles[0]
        assert radius == pytest.approx(0.1)
        w, h = world.size
        assert 0.1 < x < w - 0.1 and 0.1 < y < h - 0.1
    sizes = np.array(sizes)
    assert sizes.min() >= 4.0 and sizes.max() <= 8.0
    assert sizes.min() < 4.2 and sizes.max() > 7.8  # uniform over the whole range


def test_cluttered_rooms_follow_the_paper():
    config = ClutteredRoomConfig()
    densities, squares, rounds = [], 0, 0
    for seed in range(100):
        world = config.generate(np.random.default_rng(seed))
        w, h = world.size
        assert 5.0 <= w <= 10.0 and 5.0 <= h <= 10.0
        poles = np.flatnonzero(~world.is_wall)
        densities.append(len(poles) / (w * h))
        inner_walls = int(world.is_wall.sum()) - 4
        assert 1 <= inner_walls <= 3
        boxes = world.obstacles.num_boxes
        squares += int(np.sum(poles < boxes))
        rounds += int(np.sum(poles >= boxes))
        sizes = np.concatenate(
            [world.obstacles.boxes[poles[poles < boxes], 2] * 2, world.obstacles.circles[:, 2] * 2]
        )
        assert sizes.min() >= 0.1 - 1e-9 and sizes.max() <= 0.4 + 1e-9
        # Poles do not overlap each other or walls.
        for p in poles:
            centre = world.obstacles.centre(p)
            others = np.delete(signed_distances(centre, world.obstacles)[0], p)
            assert others.min() > 0.0
        assert not world.is_wall[world.target]
    assert max(densities) <= 0.25 + 0.02  # rounding of the pole count
    assert np.mean(densities) == pytest.approx(0.15, abs=0.03)
    assert 0.35 < squares / (squares + rounds) < 0.65


def test_cluttered_poles_prefer_corners_and_clusters():
    """More poles stand near walls or other poles than uniform placement would give."""
    config = ClutteredRoomConfig()
    uniform = ClutteredRoomConfig(corner_probability=0.0, cluster_probability=0.0)

    def near_fraction(cfg):
        near = total = 0
        for seed in range(60):
            world = cfg.generate(np.random.default_rng(seed))
            for p in np.flatnonzero(~world.is_wall):
                others = np.delete(
                    signed_distances(world.obstacles.centre(p), world.obstacles)[0], p
                )
                near += others.min() < 0.5
                total += 1
        return near / total

    assert near_fraction(config) > near_fraction(uniform) + 0.15


def test_start_poses_are_free_far_and_reachable():
    task = TaskConfig()
    for cfg in (SimpleRoomConfig(), ClutteredRoomConfig()):
        for seed in range(30):
            rng = np.random.default_rng(seed)
            world = cfg.generate(rng)
            try:
                pose = sample_start_pose(world, task, rng)
            except WorldGenerationError:
                continue  # the env then draws another room
            assert clearance(pose[None, :2], world.obstacles)[0] >= 0.18 + 0.05 - 1e-9
            assert target_gap(world, pose[:2], 0.18) >= 1.0 - 1e-9


@pytest.mark.parametrize(
    ("config", "kwargs", "field"),
    [
        (SimpleRoomConfig, {"size_range": (8.0, 4.0)}, "size_range"),
        (SimpleRoomConfig, {"size_range": (0.0, 4.0)}, "size_range"),
        (SimpleRoomConfig, {"pole_diameter": -0.2}, "pole_diameter"),
        (SimpleRoomConfig, {"pole_diameter": 1.9, "size_range": (1.5, 2.0)}, "no room"),
        (ClutteredRoomConfig, {"pole_density_range": (0.3, 0.1)}, "pole_density_range"),
        (ClutteredRoomConfig, {"square_pole_fraction": 1.5}, "square_pole_fraction"),
        (ClutteredRoomConfig, {"corner_probability": 0.8, "cluster_probability": 0.8}, "<= 1"),
        (ClutteredRoomConfig, {"max_attempts": 0}, "max_attempts"),
        (ClutteredRoomConfig, {"inner_wall_count": (3, 1)}, "inner_wall_count"),
    ],
)
def test_bad_room_configs_name_the_field(config, kwargs, field):
    with pytest.raises((ValueError, TypeError), match=field):
        config(**kwargs)


def test_impossible_pole_density_fails_clearly():
    config = ClutteredRoomConfig(
        size_range=(5.0, 5.0),
        pole_density_range=(2.0, 2.0),
        pole_diameter_range=(0.4, 0.4),
        max_attempts=20,
    )
    with pytest.raises(WorldGenerationError, match="could not place pole"):
        config.generate(np.random.default_rng(0))


def test_uniform_is_generator_uniform_number_for_number():
    low, high = np.array([0.25, -3.0]), np.array([4.5, 2.0])
    ours, numpy_own = np.random.default_rng(5), np.random.default_rng(5)
    for _ in range(3):
        assert uniform(ours, -np.pi, np.pi) == numpy_own.uniform(-np.pi, np.pi)
        assert np.array_equal(uniform(ours, 4.0, 8.0, 2), numpy_own.uniform(4.0, 8.0, size=2))
        assert np.array_equal(
            uniform(ours, low, high, (7, 2)), numpy_own.uniform(low, high, size=(7, 2))
        )
    assert ours.random() == numpy_own.random()  # the same draws consumed


def test_rectangular_walls_of_many_rooms_are_each_rooms_walls():
    rng = np.random.default_rng(0)
    bounds = np.column_stack([rng.uniform(-1, 1, (6, 2)), rng.uniform(2, 9, (6, 2))])
    batch = rectangular_walls(bounds, 0.1)
    assert batch.shape == (6, 4, 5)
    for row, walls in zip(bounds, batch, strict=True):
        assert np.array_equal(rectangular_walls(tuple(float(v) for v in row), 0.1), walls)
    x_min, y_min, x_max, _ = bounds[0]
    assert np.array_equal(
        batch[0, 0], [(x_min + x_max) / 2, y_min - 0.05, (x_max - x_min) / 2 + 0.1, 0.05, 0.0]
    )
