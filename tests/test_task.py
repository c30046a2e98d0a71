"""Task semantics on hand-built worlds, for both backends.

Room: interior [0, 6] x [0, 4] m; robot radius 0.18 m; reach distance 0.1 m; target pole
radius 0.1 m unless stated otherwise.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import env_in, room_world

R = 0.18
POLE = 0.1


def step(env, action):
    _, reward, terminated, truncated, info = env.step(np.asarray(action, dtype=np.float32))
    return reward, terminated, truncated, info


@pytest.mark.parametrize(("gap", "event"), [(0.09, "reached"), (0.11, "none")])
def test_grazing_the_pole(backend, gap, event):
    offset = R + POLE + gap  # closest centre distance along the path
    env = env_in(room_world(), (1.5, 2.0 + offset, 0.0), backend)
    reward, terminated, _, info = step(env, (2.0, 0.0))  # passes x = 3 (the pole) at x = 3.5
    assert info["event"] == event
    assert reward == (1.0 if event == "reached" else 0.0)
    assert terminated == (event == "reached")
    env.close()


def test_path_into_wall_collides_at_contact(backend):
    env = env_in(room_world(circles=[(1.0, 1.0, 0.1)]), (3.0, 2.5, math.pi / 2), backend)
    reward, terminated, _, info = step(env, (2.0, 0.0))  # forward = +y, wall face at y = 4
    assert info["event"] == "collision" and reward == -1.0 and terminated
    assert info["robot_pose"][1] == pytest.approx(4.0 - R, abs=2e-3)
    assert info["robot_pose"][0] == pytest.approx(3.0, abs=1e-9)
    env.close()


def test_target_inside_wall_collides(backend):
    env = env_in(room_world(circles=[(1.0, 1.0, 0.1)]), (5.0, 2.0, 0.0), backend)
    _, terminated, _, info = step(env, (1.05, 0.0))  # end at x = 6.05, inside the wall
    assert info["event"] == "collision" and terminated
    env.close()


def test_target_outside_room_collides(backend):
    env = env_in(room_world(circles=[(1.0, 1.0, 0.1)]), (3.0, 3.0, 0.0), backend)
    _, _, _, info = step(env, (0.0, 2.0))  # left = +y: beyond the wall at y = 4
    assert info["event"] == "collision"
    assert info["robot_pose"][1] == pytest.approx(4.0 - R, abs=2e-3)
    env.close()


def test_free_move_ends_at_target_facing_travel(backend):
    env = env_in(room_world(circles=[(5.0, 3.5, 0.1)]), (2.0, 1.0, 0.0), backend)
    reward, terminated, truncated, info = step(env, (1.0, 1.0))
    assert info["event"] == "none" and reward == 0.0 and not terminated and not truncated
    assert info["robot_pose"] == pytest.approx([3.0, 2.0, math.pi / 4])
    env.close()


def test_zero_action_keeps_heading(backend):
    env = env_in(room_world(circles=[(5.0, 3.5, 0.1)]), (2.0, 1.0, 0.7), backend)
    _, _, _, info = step(env, (0.0, 0.0))
    assert info["event"] == "none"
    assert info["robot_pose"] == pytest.approx([2.0, 1.0, 0.7])
    env.close()


def test_pole_behind_wall_is_not_reached_through_it(backend):
    inner_wall = (3.0, 2.0, 1.0, 0.05, math.pi / 2)  # vertical wall at x = 3, y in [1, 3]
    world = room_world(walls=[inner_wall], circles=[(3.6, 2.0, 0.1)])
    env = env_in(world, (2.0, 2.0, 0.0), backend)
    _, _, _, info = step(env, (2.0, 0.0))
    assert info["event"] == "collision"
    assert info["robot_pose"][0] == pytest.approx(3.0 - 0.05 - R, abs=2e-3)
    env.close()


def test_pole_before_wall_is_reached(backend):
    env = env_in(room_world(circles=[(5.0, 2.0, 0.1)]), (4.0, 2.0, 0.0), backend)
    _, _, _, info = step(env, (2.0, 0.0))  # the pole stands between the robot and the wall
    assert info["event"] == "reached"
    assert info["robot_pose"][0] == pytest.approx(5.0 - POLE - R - 0.1, abs=2e-3)
    env.close()


def test_wall_before_pole_collides(backend):
    # The pole hides 0.05 m behind a thin wall: its reach zone starts beyond the wall's face.
    inner_wall = (3.0, 2.0, 1.0, 0.05, math.pi / 2)
    world = room_world(walls=[inner_wall], circles=[(3.2, 2.0, 0.1)])
    env = env_in(world, (1.5, 2.0, 0.0), backend)
    _, _, _, info = step(env, (2.0, 0.0))
    assert info["event"] == "collision"
    env.close()


def test_square_target_pole(backend):
    world = room_world(boxes=[(3.0, 2.0, 0.15, 0.15, 0.3)], circles=[], target=0)
    env = env_in(world, (1.0, 2.0, 0.0), backend)
    _, _, _, info = step(env, (2.0, 0.0))
    assert info["event"] == "reached"
    env.close()


def test_other_poles_are_obstacles(backend):
    world = room_world(circles=[(5.0, 1.0, 0.1), (3.0, 2.0, 0.2)], target=0)
    env = env_in(world, (1.5, 2.0, 0.0), backend)
    _, _, _, info = step(env, (2.0, 0.0))
    assert info["event"] == "collision"
    assert info["robot_pose"][0] == pytest.approx(3.0 - 0.2 - R, abs=2e-3)
    env.close()


def test_truncation_after_max_targets(backend):
    env = env_in(
        room_world(circles=[(5.5, 3.5, 0.1)]), (2.0, 2.0, 0.0), backend, task={"max_targets": 3}
    )
    results = [step(env, (0.1, 0.0)) for _ in range(3)]
    assert [r[2] for r in results] == [False, False, True]
    assert not any(r[1] for r in results)
    assert results[-1][3]["targets_proposed"] == 3
    env.close()


def test_clipped_action_is_reported(backend):
    env = env_in(room_world(circles=[(5.5, 3.5, 0.1)]), (2.0, 2.0, 0.0), backend)
    _, _, _, info = step(env, (5.0, 0.0))
    assert info["action_clipped"]
    assert info["robot_pose"][0] == pytest.approx(4.0)
    env.close()


def test_compiled_start_pose_check_matches_the_numpy_reference(monkeypatch):
    """The start poses of a reset are the same with and without numba (the candidate check)."""
    from lidar_nav_envs import task as task_module
    from lidar_nav_envs._optional import compiled_kernels
    from lidar_nav_envs.task import TaskConfig, _first_start_candidate
    from lidar_nav_envs.worlds import ClutteredRoomConfig

    if compiled_kernels() is None:
        pytest.skip("numba not installed or disabled")
    config = TaskConfig()
    rng = np.random.default_rng(0)
    cases = []
    for seed in range(40):
        world = ClutteredRoomConfig().generate(np.random.default_rng(seed))
        x_min, y_min, x_max, y_max = world.bounds
        for _ in range(5):
            points = rng.uniform((x_min, y_min), (x_max, y_max), size=(int(rng.integers(1, 9)), 2))
            cases.append((world, points))
    compiled = [_first_start_candidate(w, config, p) for w, p in cases]
    monkeypatch.setattr(task_module, "compiled_kernels", lambda: None)
    reference = [_first_start_candidate(w, config, p) for w, p in cases]
    assert compiled == reference
    assert -1 in reference and max(reference) > 0
