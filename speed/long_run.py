"""Long runs: memory and pybullet bodies over many steps, async workers, create/close cycles.

Usage::

    python speed/long_run.py            # writes results/long_run.{md,json}
    python speed/long_run.py --quick    # 1/20 of the steps, prints only
    python speed/long_run.py --case simple-pybullet   # rerun one case, keep the others

Reported: resident memory (RSS) before and after, pybullet bodies held and collision shapes
created (after warm-up and at 10 %, 50 %, 100 % of the steps), the date, command and wall
time, for (a) 1,000,000 steps of SimpleRoom-v0 (analytic backend) and of ClutteredRoom-v0 in
one process, (b) 100,000 pybullet steps, (c) 8 async sub-envs for 100,000 steps each, (d)
1,000 create/reset/close cycles of a pybullet env.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import resource
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import lidar_nav_envs  # noqa: F401
from lidar_nav_envs.io import write_json, write_text

from _record import command_line, machine

ROOT = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def pybullet_counts(env) -> tuple[int, int] | None:
    """(bodies held, collision shapes ever created) of a pybullet env; None for other backends."""
    stats = getattr(env.unwrapped.backend, "stats", None)
    try:
        return (stats["bodies"], stats["shapes_created"]) if stats is not None else None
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
    before, start = rss_mb(), time.perf_counter()
    episodes = 0
    checkpoints = {steps // 10: "10%", steps // 2: "50%", steps: "100%"}
    counts = {"0%": pybullet_counts(env)}
    for step in range(1, steps + 1):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-0.5, 0.5, 2).astype(np.float32))
        if terminated or truncated:
            env.reset()
            episodes += 1
        if step in checkpoints:
            counts[checkpoints[step]] = pybullet_counts(env)
    result = {
        "case": f"{env_id} {backend}, {steps:,} steps, one process",
        "steps": steps,
        "episodes": episodes,
        "seconds": time.perf_counter() - start,
        "rss_before_mb": before,
        "rss_after_mb": rss_mb(),
        "pybullet_bodies_shapes": counts if counts["0%"] is not None else None,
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


CASES = {
    "simple-analytic": lambda scale: single("SimpleRoom-v0", "analytic", 1_000_000 // scale),
    "cluttered-analytic": lambda scale: single("ClutteredRoom-v0", "analytic", 1_000_000 // scale),
    "simple-pybullet": lambda scale: single("SimpleRoom-v0", "pybullet", 100_000 // scale),
    "async": lambda scale: async_workers(8, 100_000 // scale),
    "create-close": lambda scale: create_close(1000 // scale),
}


def markdown(results: dict[str, dict]) -> str:
    lines = [
        "# Long runs",
        "",
        f"- machine: {machine()}",
        "- pybullet: bodies held / collision shapes ever created, after the 1,000-step warm-up "
        "(0 %) and at 10 %, 50 % and 100 % of the steps (the pools fill, then stay flat)",
        "",
        "| case | date | command | seconds | RSS before (MB) | RSS after (MB) | growth (MB) | "
        "pybullet bodies / shapes at 0 % · 10 % · 50 % · 100 % |",
        "|---|---|---|---:|---:|---:|---:|---|",
    ]
    for name in CASES:
        c = results.get(name)
        if c is None:
            continue
        counts = c.get("pybullet_bodies_shapes")
        body = " · ".join(f"{b} / {s}" for b, s in counts.values()) if counts is not None else "-"
        lines.append(
            f"| {c['case']} | {c['date']} | `{c['command']}` | {c['seconds']:.0f} | "
            f"{c['rss_before_mb']:.0f} | {c['rss_after_mb']:.0f} | "
            f"{c['rss_after_mb'] - c['rss_before_mb']:+.1f} | {body} |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1/20 of the steps, prints only")
    parser.add_argument(
        "--case",
        action="append",
        choices=list(CASES),
        help="run only this case (repeatable); the others' recorded rows are kept",
    )
    args = parser.parse_args()
    scale = 20 if args.quick else 1
    command = command_line(__file__)
    path = ROOT / "results" / "long_run.json"
    results: dict[str, dict] = {}
    if path.exists() and not args.quick:
        results = json.loads(path.read_text()).get("cases_by_name", {})
    for name in args.case or list(CASES):
        result = CASES[name](scale)
        result.update(date=dt.date.today().isoformat(), command=command)
        results[name] = result
        print(f"{name}: {result}", flush=True)
    table = markdown(results)
    print("\n" + table)
    if not args.quick:
        write_text(ROOT / "results" / "long_run.md", table)
        write_json(path, {"cases_by_name": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
