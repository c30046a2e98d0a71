"""Env throughput: steps per second per env x observation x backend, single process.

Usage::

    python benchmarks/throughput.py            # full run, writes results/throughput.{md,json}
    python benchmarks/throughput.py --quick    # a few seconds, prints only

Each case runs a fixed, seeded action sequence (uniform in [-0.5, 0.5] m, so episodes last a
realistic number of steps) with automatic resets, pinned to one core, after a warm-up. Reported:
steps/s including resets, mean episode length, time per step alone and per reset alone.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import lidar_nav_envs  # noqa: F401
from lidar_nav_envs.io import write_json, write_text

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Case:
    env_id: str
    backend: str
    observation: str
    steps_per_second: float
    mean_episode_length: float
    step_us: float
    reset_ms: float


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def measure(env_id: str, backend: str, observation: str, steps: int) -> Case:
    env = gym.make(env_id, backend=backend, observation=observation)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.5, 0.5, size=(steps, 2)).astype(np.float32)
    env.reset(seed=0)
    for action in actions[: max(20, steps // 10)]:  # warm-up (numba cache, pools)
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    env.reset(seed=1)
    step_time = reset_time = 0.0
    episodes = 0
    start = time.perf_counter()
    for action in actions:
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        t1 = time.perf_counter()
        step_time += t1 - t0
        if terminated or truncated:
            env.reset()
            reset_time += time.perf_counter() - t1
            episodes += 1
    total = time.perf_counter() - start
    env.close()
    return Case(
        env_id=env_id,
        backend=backend,
        observation=observation,
        steps_per_second=steps / total,
        mean_episode_length=steps / max(episodes, 1),
        step_us=step_time / steps * 1e6,
        reset_ms=reset_time / max(episodes, 1) * 1e3,
    )


def latent_vector_env(encoder: str, num_envs: int, steps: int, precision: str) -> dict:
    """A vector env of ``num_envs`` SimpleRoom envs with one batched encoder call per step.

    Returns env steps/s (summed over sub-envs) and the time per vector step spent simulating
    (scans), drawing images and encoding.
    """
    import torch
    from lidar_nav_envs.wrappers import LatentPipeline

    torch.set_num_threads(2)
    envs = gym.make_vec(
        "SimpleRoom-v0", num_envs=num_envs, vectorization_mode="sync", backend="analytic"
    )
    pipeline = LatentPipeline(encoder, envs.get_attr("lidar")[0], precision=precision)
    rng = np.random.default_rng(0)
    scans, _ = envs.reset(seed=0)
    timing = {"sim": 0.0, "image": 0.0, "encode": 0.0}
    for step in range(steps + 5):
        if step == 5:  # warm-up done
            timing = dict.fromkeys(timing, 0.0)
            start = time.perf_counter()
        t0 = time.perf_counter()
        scans, *_ = envs.step(rng.uniform(-0.5, 0.5, size=(num_envs, 2)).astype(np.float32))
        t1 = time.perf_counter()
        inputs = pipeline.inputs(scans)
        t2 = time.perf_counter()
        pipeline.encoder.encode(inputs)
        t3 = time.perf_counter()
        timing["sim"] += t1 - t0
        timing["image"] += t2 - t1
        timing["encode"] += t3 - t2
    total = time.perf_counter() - start
    envs.close()
    return {
        "encoder": encoder,
        "num_envs": num_envs,
        "precision": precision,
        "env_steps_per_second": steps * num_envs / total,
        **{f"{k}_ms_per_vector_step": v / steps * 1e3 for k, v in timing.items()},
    }


def raytest_alone_us(env_id: str, repeats: int) -> float:
    """Median time of the bare ``rayTestBatch`` call for one scan in the env's pybullet scene."""
    from lidar_nav_envs.geometry import rotate
    from lidar_nav_envs.sim.pybullet_backend import RAY_HEIGHT

    env = gym.make(env_id, backend="pybullet").unwrapped
    env.reset(seed=1)
    scene = env.backend._scene
    x, y, yaw = env.robot_pose
    directions = rotate(env.lidar.beam_directions, yaw)
    starts = np.column_stack(
        [
            np.full(len(directions), x),
            np.full(len(directions), y),
            np.full(len(directions), RAY_HEIGHT),
        ]
    )
    ends = starts.copy()
    ends[:, :2] += directions * env.lidar.max_range
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        scene.client.rayTestBatch(starts, ends, numThreads=scene.num_threads)
        times.append(time.perf_counter() - t0)
    env.close()
    return float(np.median(times) * 1e6)


def ratios(cases: list[Case], raytest: dict[str, float]) -> list[str]:
    by = {(c.env_id, c.backend, c.observation): c for c in cases}
    lines = ["", "| ratio | value | goal |", "|---|---:|---|"]
    for env_id in ("SimpleRoom-v0", "ClutteredRoom-v0"):
        fast, slow = by[(env_id, "analytic", "scan")], by[(env_id, "pybullet", "scan")]
        lines.append(
            f"| {env_id}: analytic / pybullet steps/s | "
            f"{fast.steps_per_second / slow.steps_per_second:.1f}x | >= 10x |"
        )
        lines.append(
            f"| {env_id}: pybullet step / bare rayTestBatch | "
            f"{slow.step_us / raytest[env_id]:.2f} | <= 1.3 |"
        )
        image = by[(env_id, "analytic", "image")]
        lines.append(
            f"| {env_id}: image step / scan step (analytic) | "
            f"{image.step_us / fast.step_us:.2f} | <= 1.10 |"
        )
    return lines


def markdown(cases: list[Case], command: str) -> str:
    lines = [
        "# Env throughput (single process, one core)",
        "",
        f"- date: {dt.date.today().isoformat()}",
        f"- machine: {machine()}",
        f"- command: `{command}`",
        "",
        "| env | backend | observation | steps/s | mean episode length | step (us) | reset (ms) |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for c in cases:
        lines.append(
            f"| {c.env_id} | {c.backend} | {c.observation} | {c.steps_per_second:,.0f} | "
            f"{c.mean_episode_length:.1f} | {c.step_us:,.0f} | {c.reset_ms:.2f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run, print only")
    parser.add_argument("--steps", type=int, default=None, help="steps per case")
    parser.add_argument("--output", default=str(ROOT / "results" / "throughput"))
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    cases = []
    plan = [
        (env_id, backend, "scan")
        for env_id in ("SimpleRoom-v0", "ClutteredRoom-v0")
        for backend in ("pybullet", "analytic")
    ]
    plan += [
        (env_id, "analytic", obs)
        for env_id in ("SimpleRoom-v0", "ClutteredRoom-v0")
        for obs in ("ranges", "image")
    ]
    for env_id, backend, observation in plan:
        default = 300 if backend == "pybullet" else 3000
        steps = args.steps or (default // 10 if args.quick else default)
        case = measure(env_id, backend, observation, steps)
        print(
            f"{env_id:18s} {backend:9s} {observation:6s} {case.steps_per_second:9,.0f} "
            f"steps/s  step {case.step_us:7,.0f} us  reset {case.reset_ms:6.2f} ms",
            flush=True,
        )
        cases.append(case)
    latent = []
    try:
        import lidar_nav_envs.pretrained as pretrained

        available = "image-vae-simple-k16" in pretrained.list_models()
    except ImportError:
        available = False
    if available:
        if hasattr(os, "sched_setaffinity"):  # the latent case uses both cores
            os.sched_setaffinity(0, set(range(os.cpu_count() or 1)))
        for precision in ("bf16", "fp32"):
            result = latent_vector_env(
                "image-vae-simple-k16", 16, 20 if args.quick else 100, precision
            )
            latent.append(result)
            print(
                f"latent vector env (16 envs, {precision}): "
                f"{result['env_steps_per_second']:,.0f} env steps/s",
                flush=True,
            )
    command = "python " + " ".join(
        shlex.quote(a) for a in [os.path.relpath(__file__, ROOT), *sys.argv[1:]]
    )
    raytest = {
        env_id: raytest_alone_us(env_id, 50 if args.quick else 300)
        for env_id in ("SimpleRoom-v0", "ClutteredRoom-v0")
    }
    table = markdown(cases, command) + "\n".join(ratios(cases, raytest)) + "\n"
    table += (
        "".join(
            f"\nBare rayTestBatch, {k}: {v:,.0f} us per 1080-beam scan." for k, v in raytest.items()
        )
        + "\n"
    )
    print("\n" + table)
    if not args.quick:
        write_text(Path(args.output).with_suffix(".md"), table)
        write_json(
            Path(args.output).with_suffix(".json"),
            {
                "date": dt.date.today().isoformat(),
                "machine": machine(),
                "command": command,
                "cases": [asdict(c) for c in cases],
            },
        )
        print(f"written to {args.output}.md and .json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
