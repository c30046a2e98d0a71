"""Long loops in one process: no growth in pybullet bodies, shapes or memory."""

from __future__ import annotations

import gc
import resource

import numpy as np

from lidar_nav_envs.envs import ClutteredRoomEnv, SimpleRoomEnv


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
    # pools fill early and then stay put; nothing is created per reset.
    assert counts[-1] == counts[1] and counts[-1] <= 100
    assert env.backend.stats["rebuilds"] == 0
    assert memory[-1] - memory[0] < 10
    env.close()


def test_cluttered_rooms_keep_body_count_bounded():
    env = ClutteredRoomEnv()
    env.reset(seed=0)
    limit = env.backend.max_bodies * 2  # two clients
    for _ in range(150):
        env.reset()
        assert env.backend.stats["bodies"] <= limit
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
