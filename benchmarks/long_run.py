"""Long runs: memory and pybullet bodies over many steps, async workers, create/close cycles.

Usage::

    python benchmarks/long_run.py            # writes results/long_run.{md,json}
    python benchmarks/long_run.py --quick    # 1/20 of the steps, prints only

Reported: resident memory (RSS) before and after, pybullet bodies before and after, and the
wall time, for (a) 1,000,000 steps of SimpleRoom-v0 (analytic backend) and of
ClutteredRoom-v0 in one process, (b) 100,000 pybullet steps, (c) 8 async sub-envs for 100,000
steps each, (d) 1,000 create/reset/close cycles of a pybullet env.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import resource
import shlex
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import lidar_nav_envs  # noqa: F401
from lidar_nav_envs.io import write_json, write_text

ROOT = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def bodies(env) -> int | None:
    stats = getattr(env.unwrapped.backend, "stats", None)
    try:
        return stats["bodies"] if stats is not None else None
    except RuntimeError:
        return None


def single(env_id: str, backend: str, steps: int) -> dict:
    env = gym.make(env_id, backend=backend)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(1000):  # warm-up: pools, caches, allocator
        _, _, terminated, truncated, _ = env.step(rng.uniform(-0.5, 0.5, 2).astype(np.float32))
        if terminated or truncated:
            env.reset()
    before, bodies_before, start = rss_mb(), bodies(env), time.perf_counter()
    episodes = 0
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-0.5, 0.5, 2).astype(np.float32))
        if terminated or truncated:
            env.reset()
            episodes += 1
    result = {
        "case": f"{env_id} {backend}, {steps:,} steps, one process",
        "steps": steps,
        "episodes": episodes,
        "seconds": time.perf_counter() - start,
        "rss_before_mb": before,
        "rss_after_mb": rss_mb(),
        "bodies_before": bodies_before,
        "bodies_after": bodies(env),
    }
    env.close()
    return result


def async_workers(num_envs: int, steps_each: int) -> dict:
    envs = gym.make_vec(
        "lidar_nav_envs:SimpleRoom-v0",
        num_envs=num_envs,
        vectorization_mode="async",
        backend="analytic",
    )
    rng = np.random.default_rng(0)
    envs.reset(seed=0)
    before, start = rss_mb(), time.perf_counter()
    for _ in range(steps_each):
        envs.step(rng.uniform(-0.5, 0.5, (num_envs, 2)).astype(np.float32))
    result = {
        "case": f"{num_envs} async sub-envs x {steps_each:,} steps",
        "steps": num_envs * steps_each,
        "seconds": time.perf_counter() - start,
        "rss_before_mb": before,
        "rss_after_mb": rss_mb(),
        "errors": 0,
    }
    envs.close()
    return result


def create_close(cycles: int) -> dict:
    from lidar_nav_envs.envs import SimpleRoomEnv

    for _ in range(20):
        env = SimpleRoomEnv()
        env.reset(seed=0)
        env.close()
    before, start = rss_mb(), time.perf_counter()
    for k in range(cycles):
        env = SimpleRoomEnv()
        env.reset(seed=k)
        env.step(np.array([0.3, 0.0], dtype=np.float32))
        env.close()
    return {
        "case": f"{cycles:,} pybullet create/reset/close cycles",
        "steps": cycles,
        "seconds": time.perf_counter() - start,
        "rss_before_mb": before,
        "rss_after_mb": rss_mb(),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    scale = 20 if args.quick else 1
    cases = [
        single("SimpleRoom-v0", "analytic", 1_000_000 // scale),
        single("ClutteredRoom-v0", "analytic", 1_000_000 // scale),
        single("SimpleRoom-v0", "pybullet", 100_000 // scale),
        async_workers(8, 100_000 // scale),
        create_close(1000 // scale),
    ]
    lines = [
        "# Long runs",
        "",
        f"- date: {dt.date.today().isoformat()}",
        f"- machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}",
        "- command: `python "
        + " ".join(shlex.quote(a) for a in [os.path.relpath(__file__, ROOT), *sys.argv[1:]])
        + "`",
        "",
        "| case | seconds | RSS before (MB) | RSS after (MB) | growth (MB) | pybullet bodies "
        "before / after |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for c in cases:
        body = (
            f"{c['bodies_before']} / {c['bodies_after']}"
            if c.get("bodies_before") is not None
            else "-"
        )
        lines.append(
            f"| {c['case']} | {c['seconds']:.0f} | {c['rss_before_mb']:.0f} | "
            f"{c['rss_after_mb']:.0f} | {c['rss_after_mb'] - c['rss_before_mb']:+.1f} | "
            f"{body} |"
        )
        print(lines[-1], flush=True)
    table = "\n".join(lines) + "\n"
    print("\n" + table)
    if not args.quick:
        write_text(ROOT / "results" / "long_run.md", table)
        write_json(ROOT / "results" / "long_run.json", {"cases": cases})
    return 0


if __name__ == "__main__":
    sys.exit(main())
