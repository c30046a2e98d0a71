"""Env throughput: steps per second per env x observation x backend, single process.

Usage::

    python speed/throughput.py            # full run, writes results/throughput.{md,json}
    python speed/throughput.py --quick    # a few seconds, prints only

Each case runs a fixed, seeded action sequence (uniform in [-0.5, 0.5] m, so episodes last a
realistic number of steps) with automatic resets, pinned to one core, after a warm-up. Reported:
steps/s including resets, mean episode length, time per step alone and per reset alone.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import lidar_nav_envs  # noqa: F401
from lidar_nav_envs._runtime import enable_huge_pages

from _record import command_line, machine, write_results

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
    raytest_us: float | None = None
    """pybullet only: the bare ``rayTestBatch`` of each step's scan, cast again after the step."""


class RayTestProbe:
    """Times the bare ``rayTestBatch`` call of each step's scan (pybullet backend).

    Records the arguments of the scene client's last ``rayTestBatch`` call; :meth:`replay`,
    called right after a step (outside its timing), casts the same rays in the same scene again
    and adds the time of the call alone (its result dropped at once, as a caller that needs
    nothing from it would) to :attr:`total_s`.
    """

    def __init__(self, env: gym.Env) -> None:
        client = env.unwrapped.backend._scene.client
        self._call = client.rayTestBatch
        self._last: tuple[tuple, dict] | None = None
        client.rayTestBatch = self._record
        self.total_s = 0.0

    def _record(self, *args, **kwargs):
        self._last = (args, kwargs)
        return self._call(*args, **kwargs)

    def replay(self) -> None:
        args, kwargs = self._last
        t0 = time.perf_counter()
        self._call(*args, **kwargs)
        self.total_s += time.perf_counter() - t0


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
    probe = RayTestProbe(env) if backend == "pybullet" else None
    step_time = reset_time = 0.0
    episodes = 0
    start = time.perf_counter()
    for action in actions:
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        t1 = time.perf_counter()
        step_time += t1 - t0
        if probe is not None:
            probe.replay()
        t2 = time.perf_counter()
        if terminated or truncated:
            env.reset()
            reset_time += time.perf_counter() - t2
            episodes += 1
    total = time.perf_counter() - start - (probe.total_s if probe is not None else 0.0)
    env.close()
    return Case(
        env_id=env_id,
        backend=backend,
        observation=observation,
        steps_per_second=steps / total,
        mean_episode_length=steps / max(episodes, 1),
        step_us=step_time / steps * 1e6,
        reset_ms=reset_time / max(episodes, 1) * 1e3,
        raytest_us=probe.total_s / steps * 1e6 if probe is not None else None,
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


def image_overhead_us(env_id: str, repeats: int = 2000) -> float:
    """Median time the image wrapper adds per step (drawing one scan into a fresh image)."""
    from lidar_nav_envs.wrappers import OccupancyImageObservation

    env = gym.make(env_id, backend="analytic")
    wrapper = OccupancyImageObservation(env)
    obs, _ = env.reset(seed=2)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        wrapper.observation(obs)
        times.append(time.perf_counter() - t0)
    env.close()
    return float(np.median(times) * 1e6)


def ratios(cases: list[Case], image: dict[str, float]) -> list[str]:
    by = {(c.env_id, c.backend, c.observation): c for c in cases}
    lines = ["", "| ratio | value | goal |", "|---|---:|---|"]
    for env_id in ("SimpleRoom-v0", "ClutteredRoom-v0"):
        fast, slow = by[(env_id, "analytic", "scan")], by[(env_id, "pybullet", "scan")]
        lines.append(
            f"| {env_id}: analytic / pybullet steps/s | "
            f"{fast.steps_per_second / slow.steps_per_second:.1f}x | >= 10x |"
        )
        lines.append(
            f"| {env_id}: pybullet step / its bare rayTestBatch ({slow.raytest_us:,.0f} us) | "
            f"{slow.step_us / slow.raytest_us:.2f} | <= 1.3 |"
        )
        lines.append(
            f"| {env_id}: (scan step + image preprocessing) / scan step (analytic; "
            f"{image[env_id]:.1f} us per image) | {1 + image[env_id] / fast.step_us:.2f} | "
            "<= 1.10 |"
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
    parser.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="interleaved rounds per case; the best is kept (the machine is noisy)",
    )
    parser.add_argument("--out", default=str(ROOT / "results" / "throughput"))
    args = parser.parse_args()
    enable_huge_pages()  # before torch is imported (the latent case)
    all_cores = set(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    if all_cores:
        os.sched_setaffinity(0, {min(all_cores)})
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
    best: dict[tuple[str, str, str], Case] = {}
    image: dict[str, float] = {}  # us per image, the best round's median
    rounds = 1 if args.quick else args.rounds
    for round_ in range(rounds):
        for env_id, backend, observation in plan:
            default = 300 if backend == "pybullet" else 3000
            steps = args.steps or (default // 10 if args.quick else default)
            case = measure(env_id, backend, observation, steps)
            key = (env_id, backend, observation)
            if key not in best or case.step_us < best[key].step_us:
                best[key] = case
            print(
                f"round {round_ + 1}: {env_id:18s} {backend:9s} {observation:6s} "
                f"{case.steps_per_second:9,.0f} steps/s  step {case.step_us:7,.0f} us  "
                f"reset {case.reset_ms:6.2f} ms",
                flush=True,
            )
        # Before the latent case: torch's worker threads would share the core with it.
        for env_id in ("SimpleRoom-v0", "ClutteredRoom-v0"):
            image[env_id] = min(image.get(env_id, np.inf), image_overhead_us(env_id))
    cases = [best[key] for key in plan]
    latent = []
    if all_cores:
        os.sched_setaffinity(0, all_cores)  # the latent case uses every core
    if "image-vae-simple-k16" in _bundled():
        configurations = ((16, "bf16"), (32, "bf16"), (16, "fp32"))
        best_latent: dict[tuple[int, str], dict] = {}
        for round_ in range(rounds):  # interleaved, the best kept, as for the cases above
            for num_envs, precision in configurations:
                result = latent_vector_env(
                    "image-vae-simple-k16", num_envs, 20 if args.quick else 60, precision
                )
                key = (num_envs, precision)
                rate = result["env_steps_per_second"]
                if key not in best_latent or rate > best_latent[key]["env_steps_per_second"]:
                    best_latent[key] = result
                print(
                    f"round {round_ + 1}: latent vector env ({num_envs} envs, {precision}): "
                    f"{rate:,.0f} env steps/s",
                    flush=True,
                )
        latent = [best_latent[key] for key in configurations]
    settings = [
        f"{k}={os.environ[k]}"
        for k in ("THP_MEM_ALLOC_ENABLE", "LD_PRELOAD", "MALLOC_CONF")
        if os.environ.get(k)
    ]
    command = " ".join(settings) + (" " if settings else "") + command_line(__file__)
    table = markdown(cases, command) + "\n".join(ratios(cases, image)) + "\n"
    table += (
        "\nThe bare rayTestBatch: the same 1080 rays as each step's scan, cast again in the same "
        "scene right after the step (outside its timing), its result dropped at once; mean per "
        "step. Image preprocessing: the median time of the image wrapper's observation() on one "
        "scan (2,000 calls), the best of the rounds, against the best round's scan step.\n"
    )
    if latent:
        table += (
            "\n## Latent observations in a vector env (all cores)\n\n"
            "| encoder | envs | precision | env steps/s | sim ms | image ms | encode ms |"
            "\n|---|---:|---|---:|---:|---:|---:|\n"
        )
        for r in latent:
            table += (
                f"| {r['encoder']} | {r['num_envs']} | {r['precision']} | "
                f"{r['env_steps_per_second']:,.0f} | {r['sim_ms_per_vector_step']:.1f} | "
                f"{r['image_ms_per_vector_step']:.1f} | "
                f"{r['encode_ms_per_vector_step']:.1f} |\n"
            )
        table += (
            "\nTimes are per vector step (one step of every sub-env), 60 vector steps per run, "
            "the best of the interleaved rounds; the goal is >= 400 env steps/s.\n"
        )
    print("\n" + table)
    if not args.quick:
        write_results(
            args.out,
            table,
            command,
            rounds=rounds,
            cases=[asdict(c) for c in cases],
            image_preprocessing_us=image,
            latent_vector_env=latent,
        )
    return 0


def _bundled() -> list[str]:
    try:
        from lidar_nav_envs.pretrained import list_models
    except ImportError:
        return []
    return list_models()


if __name__ == "__main__":
    sys.exit(main())
