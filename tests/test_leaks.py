"""Long loops in one process: no growth in pybullet bodies, shapes or memory."""

from __future__ import annotations

import gc
import resource

import numpy as np

from lidar_nav_envs.envs import ClutteredRoomEnv, SimpleRoomEnv
from lidar_nav_envs.sim.pybullet_backend import PyBulletBackend


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def test_thousand_reset_step_cycles_do_not_grow():
    env = SimpleRoomEnv()
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    counts, memory = [], []
    for cycle in range(1000):
        env.reset()
        env.step(rng.uniform(-2, 2, 2))
        if cycle % 250 == 249:
            counts.append(env.backend.stats["bodies"])
            memory.append(rss_mb())
    # SimpleRoom uses a handful of shape keys (two tile lengths, two widths, three radii): the
    # pools stay small and almost nothing is created per reset (a rarely used tile length may
    # be dropped after KEEP_ONE_OFF_LOADS loads and made again later).
    assert max(counts) <= 100
    assert env.backend.stats["shapes_created"] <= 200  # ~40 per client, plus re-creations
    assert env.backend.stats["rebuilds"] == 0
    assert memory[-1] - memory[0] < 10
    env.close()


def test_cluttered_rooms_keep_body_count_bounded():
    """Random pole sizes bring new shapes every room: their bodies are dropped when stale."""
    from lidar_nav_envs.sim.pybullet_backend import KEEP_ONE_OFF_LOADS

    env = ClutteredRoomEnv(backend=PyBulletBackend(max_shapes=2000))
    env.reset(seed=0)
    counts = []
    for _ in range(300):
        env.reset()
        counts.append(env.backend.stats["bodies"])
    per_room = max(counts[:5])
    assert max(counts) <= per_room * (KEEP_ONE_OFF_LOADS + 2)
    assert env.backend.stats["rebuilds"] >= 1  # 300 rooms x ~60 new shapes > 2000
    env.close()


def test_two_hundred_create_close_cycles_do_not_grow():
    for _ in range(20):
        env = SimpleRoomEnv()
        env.reset(seed=0)
        env.close()
    gc.collect()
    before = rss_mb()
    for k in range(200):
        env = SimpleRoomEnv()
        env.reset(seed=k)
        env.step(np.array([0.5, 0.0], dtype=np.float32))
        env.close()
    gc.collect()
    assert rss_mb() - before < 30
