"""Native vector env throughput: env steps/s of ``make_vec(..., "vector_entry_point")`` against
gymnasium's ``SyncVectorEnv`` of the same envs, single process.

Usage::

    python speed/vector_env.py            # full run, writes results/vector_env.{md,json}
    python speed/vector_env.py --quick    # a few seconds, prints only

Each case steps ``num_envs`` sub-envs with a fixed, seeded action sequence (uniform in
[-0.5, 0.5] m, as ``speed/throughput.py``) with gymnasium's NEXT_STEP autoreset, after a warm-up;
env steps are the transitions (a call that only resets a sub-env is not one), resets included in
the time. The process is pinned to the first core it may use. Rounds interleave the cases and the
best round is kept. One profiled round of the native env says where its time goes, and the bare
kernels (every scan of one vector step, the sensor noise of one step) give the arithmetic floor.

``--processes P`` measures every case as ``P`` processes at once, each pinned to its own core and
stepping its own vector env (the usual way to use several cores: one vector env per core); the
figure is their sum, timed over the same window (a barrier starts them together).
"""

from __future__ import annotations

import argparse
import cProfile
import multiprocessing
import os
import pstats
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import lidar_nav_envs  # noqa: F401
from lidar_nav_envs._optional import compiled_kernels

from _record import command_line, publish, round_ratios

ROOT = Path(__file__).resolve().parents[1]
ENV_IDS = ("SimpleRoom-v0", "ClutteredRoom-v0")
MODES = ("vector_entry_point", "sync")
GOALS = {"SimpleRoom-v0": 60_000, "ClutteredRoom-v0": 20_000}
PARTS = {
    "scans (cast_fans)": "cast_fans",
    "sensor noise (LidarConfig.measure_batch)": "measure_batch",
    "resets (sub-env rooms, start poses, packing)": "_reset_envs",
    "moves (move_robots)": "move_robots",
    "target geometry": "target_geometry",
    "infos": "_infos",
}


@dataclass
class Case:
    env_id: str
    mode: str
    num_envs: int
    env_steps_per_second: float
    mean_episode_length: float


def make(env_id: str, mode: str, num_envs: int) -> gym.vector.VectorEnv:
    kwargs = {"backend": "analytic"} if mode == "sync" else {}
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode=mode, **kwargs)


def rollout(envs: gym.vector.VectorEnv, actions: np.ndarray) -> tuple[int, int]:
    """Step through ``actions`` ``(T, N, 2)``; the transitions and the episodes that ended."""
    pending = np.zeros(envs.num_envs, dtype=bool)
    transitions = episodes = 0
    for action in actions:
        _, _, terminated, truncated, _ = envs.step(action)
        transitions += int(np.count_nonzero(~pending))
        pending = terminated | truncated
        episodes += int(np.count_nonzero(pending))
    return transitions, episodes


def measure(env_id: str, mode: str, num_envs: int, steps: int, worker: int = 0, barrier=None):
    """One case in this process: ``(transitions, episodes, seconds)``; ``worker`` offsets the
    seeds, ``barrier`` (where given) is waited on after the warm-up, before the timing."""
    envs = make(env_id, mode, num_envs)
    rng = np.random.default_rng([0, worker])
    actions = rng.uniform(-0.5, 0.5, size=(steps, num_envs, 2)).astype(np.float32)
    envs.reset(seed=1000 * worker)
    rollout(envs, actions[: max(5, steps // 10)])  # warm-up (numba cache, allocations)
    envs.reset(seed=1000 * worker + 1)
    if barrier is not None:
        barrier.wait()
    start = time.perf_counter()
    transitions, episodes = rollout(envs, actions)
    elapsed = time.perf_counter() - start
    envs.close()
    return transitions, episodes, elapsed


def _pinned_measure(core: int, barrier, *args) -> tuple[int, int, float]:
    os.sched_setaffinity(0, {core})
    return measure(*args, barrier=barrier)


def measure_case(env_id: str, mode: str, num_envs: int, steps: int, cores: list[int]) -> Case:
    """One case: in this process on one core, or as one pinned process per core at once."""
    if len(cores) == 1:
        transitions, episodes, elapsed = measure(env_id, mode, num_envs, steps)
        rate = transitions / elapsed
    else:
        context = multiprocessing.get_context("spawn")
        barrier = context.Manager().Barrier(len(cores))
        with context.Pool(len(cores)) as pool:
            results = pool.starmap(
                _pinned_measure,
                [(c, barrier, env_id, mode, num_envs, steps, w) for w, c in enumerate(cores)],
            )
        transitions = sum(r[0] for r in results)
        episodes = sum(r[1] for r in results)
        rate = sum(r[0] / r[2] for r in results)
    return Case(env_id, mode, num_envs, rate, transitions / max(episodes, 1))


def profile(env_id: str, num_envs: int, steps: int) -> dict[str, float]:
    """Share of the native env's profiled time per part (cumulative, so parts may nest)."""
    envs = make(env_id, "vector_entry_point", num_envs)
    actions = np.random.default_rng(0).uniform(-0.5, 0.5, size=(steps, num_envs, 2))
    envs.reset(seed=0)
    profiler = cProfile.Profile()
    profiler.enable()
    rollout(envs, actions.astype(np.float32))
    profiler.disable()
    envs.close()
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    total = sum(row[2] for row in stats.values())
    cumulative: dict[str, float] = {}
    for (_, _, name), row in stats.items():
        cumulative[name] = cumulative.get(name, 0.0) + row[3]
    return {part: cumulative.get(name, 0.0) / total for part, name in PARTS.items()}


def floor_us(env_id: str, num_envs: int, repeats: int) -> dict[str, float]:
    """The bare arithmetic of one env step, microseconds: its scan (the compiled kernel alone,
    every robot of one vector step) and its sensor noise (one batch of draws)."""
    envs = make(env_id, "vector_entry_point", num_envs)
    envs.reset(seed=0)
    base = envs.unwrapped
    kernels = compiled_kernels()
    lidar = base.lidar
    out = np.empty((num_envs, lidar.num_beams))
    rng = np.random.default_rng(0)

    def scans() -> None:
        kernels.cast_fans(
            base._poses[:, :2], base._poses[:, 2], base._everyone, lidar.beam_directions,
            base._first_beam, lidar.angle_increment, *base._scenes.args(), lidar.max_range, out,
        )  # fmt: skip

    def noise() -> None:  # the draws of LidarConfig.measure_batch alone
        shape = (num_envs, lidar.num_beams)
        rng.standard_normal(shape, dtype=np.float32)
        count = rng.binomial(num_envs * lidar.num_beams, lidar.dropout_probability)
        rng.choice(num_envs * lidar.num_beams, size=count, replace=False, shuffle=False)

    timings = {}
    for name, call in (("scan", scans), ("noise", noise)):
        best = np.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            call()
            best = min(best, time.perf_counter() - t0)
        timings[name] = best / num_envs * 1e6
    envs.close()
    return timings


def markdown(
    best: dict[tuple[str, str, int], Case],
    rounds: list[dict[str, float]],
    parts: dict[str, dict[str, float]],
    floors: dict[str, dict[str, float]],
    command: str,
    sizes: list[int],
    setting: str,
    processes: int,
) -> str:
    lines = [
        "# Native vector env throughput",
        "",
        f"- command: `{command}`",
        f"- {setting}",
        "- env steps: transitions of the sub-envs (NEXT_STEP autoreset: a call that only resets "
        "a sub-env is not one), resets included in the time; uniform [-0.5, 0.5] m actions, the "
        "default sensor noise; the best of the interleaved rounds.",
        "",
        "| env | vector env | num_envs | env steps/s | mean episode length |",
        "|---|---|---:|---:|---:|",
    ]
    for (env_id, mode, n), c in sorted(best.items()):
        lines.append(
            f"| {env_id} | {mode} | {n} | {c.env_steps_per_second:,.0f} | "
            f"{c.mean_episode_length:.1f} |"
        )
    lines += ["", "| goal | measured | goal met |", "|---|---:|---|"]
    for env_id in ENV_IDS:
        for n in sizes:
            native = best[(env_id, "vector_entry_point", n)].env_steps_per_second
            sync = best[(env_id, "sync", n)].env_steps_per_second
            lines.append(
                f"| {env_id}, {n} envs: >= {GOALS[env_id]:,} env steps/s | {native:,.0f} | "
                f"{'yes' if native >= GOALS[env_id] else 'no'} |"
            )
            per_round = round_ratios(
                rounds, f"{env_id}/vector_entry_point/{n}", f"{env_id}/sync/{n}"
            )
            lines.append(
                f"| {env_id}, {n} envs: >= 10x SyncVectorEnv | {native / sync:.1f}x (per round: "
                f"{per_round}) | {'yes' if native >= 10 * sync else 'no'} |"
            )
    lines += [
        "",
        "## Where the time goes",
        "",
        "Cumulative share of one profiled round of the native env (cProfile, which inflates the "
        "Python-heavy parts: resets most), and the arithmetic floor: the compiled scan kernel "
        "alone and one batch of noise draws, per env step.",
        "",
        "| part | " + " | ".join(ENV_IDS) + " |",
        "|---|" + "---:|" * len(ENV_IDS),
    ]
    for part in PARTS:
        lines.append(f"| {part} | " + " | ".join(f"{parts[e][part]:.0%}" for e in ENV_IDS) + " |")
    n = sizes[-1]
    for name, label in (("scan", "floor: scan kernel (us)"), ("noise", "floor: noise draws (us)")):
        lines.append(f"| {label} | " + " | ".join(f"{floors[e][name]:.1f}" for e in ENV_IDS) + " |")
    step_us = {
        e: 1e6 * processes / best[(e, "vector_entry_point", n)].env_steps_per_second
        for e in ENV_IDS
    }
    lines.append(
        "| measured env step in one process, resets included (us) | "
        + " | ".join(f"{step_us[e]:.1f}" for e in ENV_IDS)
        + " |"
    )
    lines.append(
        "| measured / floor | "
        + " | ".join(f"{step_us[e] / sum(floors[e].values()):.1f}x" for e in ENV_IDS)
        + " |"
    )
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run, print only")
    parser.add_argument(
        "--num-envs", type=int, nargs="+", default=[64], help="sub-envs per vector env"
    )
    parser.add_argument("--steps", type=int, default=None, help="vector steps per native case")
    parser.add_argument(
        "--rounds", type=int, default=3, help="interleaved rounds; the best is kept (noisy machine)"
    )
    parser.add_argument(
        "--processes",
        type=int,
        default=1,
        help="measure each case as this many processes at once, one per core, and sum them",
    )
    parser.add_argument(
        "--setting",
        default="one process on one core, other work on the machine as it was",
        help="how the machine was used during the run, written beside the figures",
    )
    parser.add_argument("--out", default=str(ROOT / "results" / "vector_env"))
    args = parser.parse_args()
    available = sorted(os.sched_getaffinity(0))
    if not 1 <= args.processes <= len(available):
        parser.error(
            f"--processes must be between 1 and the {len(available)} cores this process may use, "
            f"got {args.processes}"
        )
    cores = available[: args.processes]
    os.sched_setaffinity(0, {cores[0]})
    steps = args.steps or (20 if args.quick else 200)
    rounds = 1 if args.quick else args.rounds
    best: dict[tuple[str, str, int], Case] = {}
    per_round: list[dict[str, float]] = []
    for r in range(rounds):
        row: dict[str, float] = {}
        for env_id in ENV_IDS:
            for n in args.num_envs:
                for mode in MODES:
                    # the same steps for both: a shorter window would count fewer resets
                    case = measure_case(env_id, mode, n, steps, cores)
                    row[f"{env_id}/{mode}/{n}"] = case.env_steps_per_second
                    key = (env_id, mode, n)
                    if (
                        key not in best
                        or case.env_steps_per_second > best[key].env_steps_per_second
                    ):
                        best[key] = case
                    print(f"round {r + 1}: {asdict(case)}", flush=True)
        per_round.append(row)
    n = args.num_envs[-1]
    parts = {e: profile(e, n, max(10, steps // 2)) for e in ENV_IDS}
    floors = {e: floor_us(e, n, 5 if args.quick else 20) for e in ENV_IDS}
    command = command_line(__file__)
    table = markdown(
        best, per_round, parts, floors, command, args.num_envs, args.setting, args.processes
    )
    publish(
        table,
        None if args.quick else args.out,
        command,
        cases=[asdict(c) for c in best.values()],
        rounds=per_round,
        profile_shares=parts,
        floor_us_per_env_step=floors,
        processes=args.processes,
        cores=cores,
        setting=args.setting,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
