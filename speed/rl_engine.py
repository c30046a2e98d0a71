"""TD3 engines side by side: stable-baselines3 (today's path) against lidar_nav_envs.td3.

Usage::

    python speed/rl_engine.py                  # writes results/rl_engine.{md,json}
    python speed/rl_engine.py --quick          # short, prints only
    python speed/rl_engine.py --parts throughput --setups oracle,range-vae
    python speed/rl_engine.py --parts throughput --engines engine-fast --vector-envs sync,native

In one process, one torch thread, fp32 (bf16 is emulated, hence slow, on CPUs without AMX):

- *throughput*: the median over interleaved rounds of env steps/s while training, after
  ``learning_starts`` steps of warm-up, of stable-baselines3's TD3 as ``lidar-nav train``
  builds it (``rl.build_agent`` on ``rl.make_vec_env``: 4 envs, batch 256, update-to-data
  ratio 1) and of the engine with the seeds stacked in one process, per seed and aggregated,
  with the engine's time split per env step (env, encoding, update, rest), its training envs
  a ``SyncVectorEnv`` (``sync``) or the native vector env (``native``, as ``lidar-nav train``
  steps them on the analytic backend);
- *solved*: wall-clock seconds until the deterministic policy succeeds in >= 0.9 of the 20
  evaluation episodes (every 2,000 env steps, as ``lidar-nav train``), per seed, on the oracle
  observation: today's path (``rl.train_agent``, one seed after the other) against the engine
  (all seeds in one process: a seed's time is the wall time of the whole stack).
"""

from __future__ import annotations

import argparse
import datetime as dt
import functools
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import lidar_nav_envs  # noqa: F401

from _record import command_line, machine, write_results

ROOT = Path(__file__).resolve().parents[1]

SETUPS = {  # lidar-nav experiment's setups the engine trains (frozen encoders, the oracle)
    "oracle": {"observation": "oracle", "encoder": None},
    "range-vae": {"observation": "latent", "encoder": "range-vae-simple-k16"},
    "image-vae": {"observation": "latent", "encoder": "image-vae-simple-k16"},
}
SOLVED_SUCCESS = 0.9
VECTOR_ENVS = ("sync", "native")


def todays_path() -> dict:
    """stable-baselines3 as ``lidar-nav train`` ran before the batched engine (4 envs, batch 256,
    update-to-data ratio 1): the baseline of every speed-up here, as AgentConfig fields."""
    from lidar_nav_envs.td3 import SB3_SETTINGS

    fields = ("num_envs", "batch_size", "gradient_steps")
    return {"engine": "sb3", **{name: getattr(SB3_SETTINGS, name) for name in fields}}


def engine_configs():
    from lidar_nav_envs.td3 import FAST_TD3, SB3_SETTINGS

    return {"engine-sb3-settings": SB3_SETTINGS, "engine-fast": FAST_TD3}


@dataclass
class Throughput:
    setup: str
    engine: str
    vector_env: str
    seeds: int
    utd_ratio: float
    batch_size: int
    steps_per_second: float
    aggregate_steps_per_second: float
    env_ms: float
    encoding_ms: float
    update_ms: float
    rest_ms: float


@dataclass
class Solved:
    engine: str
    utd_ratio: float
    batch_size: int
    seconds_to_solved: list[float | None]
    steps_to_solved: list[int | None]
    median_seconds: float | None
    max_steps: int


def agent_config(setup: str, **fields):
    from lidar_nav_envs.rl import AgentConfig

    return replace(
        AgentConfig(goal_in_observation=True, encoder_precision="fp32"), **SETUPS[setup], **fields
    )


def make_env_factory(setup: str):
    """One env of ``setup`` as the engine steps it (latents encoded by the engine)."""
    from lidar_nav_envs.rl.envs import scan_env

    return functools.partial(scan_env, agent_config(setup))


def vector_env_factory(setup: str, vector_env: str):
    """The engine's training envs of ``setup``: ``None`` (its default ``SyncVectorEnv``) or the
    native vector env; ``None`` too where ``setup`` has no native env."""
    from lidar_nav_envs.rl.envs import native_vector_env

    return native_vector_env(agent_config(setup)) if vector_env == "native" else None


def sb3_throughput(setup: str, warmup: int, steps: int) -> Throughput:
    from lidar_nav_envs.rl import build_agent, make_vec_env

    config = agent_config(setup, learning_starts=warmup, **todays_path())
    venv = make_vec_env(config)
    agent = build_agent(config, venv)
    agent.learn(total_timesteps=warmup)
    start = time.perf_counter()
    agent.learn(total_timesteps=steps, reset_num_timesteps=False)
    rate = steps / (time.perf_counter() - start)
    venv.close()
    nan = float("nan")
    return Throughput(setup, "stable-baselines3", "", 1, 1.0, 256, rate, rate, nan, nan, nan, nan)


def engine_throughput(
    setup: str, name: str, td3, seeds: int, warmup: int, steps: int, vector_env: str = "sync"
):
    from lidar_nav_envs.td3 import Schedule, train_seeds

    td3 = replace(td3, learning_starts=warmup)
    make_vector_env = vector_env_factory(setup, vector_env)
    with tempfile.TemporaryDirectory() as tmp:
        # One evaluation, at the end (excluded below); the warm-up rate is measured apart.
        fill = train_seeds(
            make_env_factory(setup),
            Path(tmp) / "fill",
            seeds=range(seeds),
            td3=td3,
            schedule=Schedule(total_steps=warmup, epoch_steps=10**9, eval_episodes=1),
            encoder=SETUPS[setup]["encoder"],
            make_vector_env=make_vector_env,
        )
        full = train_seeds(
            make_env_factory(setup),
            Path(tmp) / "full",
            seeds=range(seeds),
            td3=td3,
            schedule=Schedule(total_steps=warmup + steps, epoch_steps=10**9, eval_episodes=1),
            encoder=SETUPS[setup]["encoder"],
            make_vector_env=make_vector_env,
        )
    split = {
        k: getattr(full.time_split, k) - getattr(fill.time_split, k)
        for k in ("env", "encoding", "update", "rest")
    }
    seconds = sum(split.values())
    rate = steps / seconds
    per_step_ms = {k: v * 1e3 / (steps * seeds) for k, v in split.items()}
    return Throughput(
        setup,
        name,
        vector_env,
        seeds,
        td3.utd_ratio,
        td3.batch_size,
        rate,
        rate * seeds,
        per_step_ms["env"],
        per_step_ms["encoding"],
        per_step_ms["update"],
        per_step_ms["rest"],
    )


def _first_solved(rows) -> tuple[float | None, int | None]:
    for row in rows:
        if float(row["success_rate"]) >= SOLVED_SUCCESS:
            return float(row["wall_seconds"]), int(row["steps"])
    return None, None


def _median(values: list[float | None]) -> float | None:
    """The median with unsolved seeds counted as infinitely slow (None if most are)."""
    ordered = sorted(values, key=lambda v: float("inf") if v is None else v)
    middle = ordered[(len(ordered) - 1) // 2] if len(ordered) % 2 else None
    if len(ordered) % 2 == 0:
        a, b = ordered[len(ordered) // 2 - 1], ordered[len(ordered) // 2]
        middle = None if a is None or b is None else (a + b) / 2
    return middle


def sb3_solved(seeds: int, max_steps: int) -> Solved:
    from lidar_nav_envs.io import read_csv_rows
    from lidar_nav_envs.rl import train_agent

    seconds, steps = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(seeds):
            run = Path(tmp) / f"seed-{seed}"
            train_agent(
                agent_config("oracle", seed=seed, total_steps=max_steps, **todays_path()),
                run,
                progress=False,
            )
            s, n = _first_solved(read_csv_rows(run / "evaluations.csv"))
            seconds.append(s)
            steps.append(n)
            print(f"  stable-baselines3 seed {seed}: solved after {s} s, {n} steps", flush=True)
    return Solved("stable-baselines3", 1.0, 256, seconds, steps, _median(seconds), max_steps)


def engine_solved(name: str, td3, seeds: int, max_steps: int) -> Solved:
    from lidar_nav_envs.io import read_csv_rows
    from lidar_nav_envs.td3 import Schedule, seed_dir, train_seeds

    with tempfile.TemporaryDirectory() as tmp:
        train_seeds(
            make_env_factory("oracle"),
            tmp,
            seeds=range(seeds),
            td3=td3,
            schedule=Schedule(total_steps=max_steps),
        )
        found = [
            _first_solved(read_csv_rows(seed_dir(tmp, s) / "evaluations.csv")) for s in range(seeds)
        ]
    seconds = [s for s, _ in found]
    print(f"  {name}: solved after {seconds} s, {[n for _, n in found]} steps", flush=True)
    return Solved(
        name,
        td3.utd_ratio,
        td3.batch_size,
        seconds,
        [n for _, n in found],
        _median(seconds),
        max_steps,
    )


def _fmt(value: float | None) -> str:
    return "not solved" if value is None else f"{value:,.0f}"


def markdown(throughputs: list[Throughput], solved: list[Solved], command: str, seeds: int) -> str:
    lines = [
        f"# TD3 engines side by side ({dt.date.today().isoformat()})",
        "",
        f"Machine: {machine()}. Command: `{command}`.",
        "SimpleRoom-v0, analytic backend, goal in the observation, one torch thread, fp32; "
        "stable-baselines3 as `lidar-nav train` builds it (4 envs, batch 256, update-to-data "
        f"ratio 1); the engine with {seeds} seeds stacked in one process. The machine is "
        "shared: compare rows of one run, not runs.",
        "",
    ]
    if throughputs:
        lines += [
            "## Throughput while training",
            "",
            "| setup | engine | training envs | seeds | UTD | batch | env steps/s per seed | "
            "aggregated | x SB3 (aggregated) | env ms | encoding ms | update ms | rest ms | "
            "env share |",
            "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        base = {t.setup: t.aggregate_steps_per_second for t in throughputs if t.seeds == 1}
        for t in throughputs:
            total_ms = t.env_ms + t.encoding_ms + t.update_ms + t.rest_ms
            ms = (
                "| | | | | "
                if t.engine == "stable-baselines3"
                else f"| {t.env_ms:.3f} | {t.encoding_ms:.3f} | {t.update_ms:.3f} "
                f"| {t.rest_ms:.3f} | {t.env_ms / total_ms:.0%} "
            )
            ratio = (
                t.aggregate_steps_per_second / base[t.setup] if t.setup in base else float("nan")
            )
            lines.append(
                f"| {t.setup} | {t.engine} | {t.vector_env} | {t.seeds} | {t.utd_ratio:g} | "
                f"{t.batch_size} | "
                f"{t.steps_per_second:,.0f} | {t.aggregate_steps_per_second:,.0f} | "
                f"{ratio:.1f} {ms}|"
            )
        lines += [
            "",
            "ms columns: the engine's wall time per env step (of one seed) in its envs, the "
            "frozen encoder, replay sampling plus gradient updates, and the rest (policy "
            "calls, noise, replay writes); env share: env ms of their sum. Training envs: "
            "`sync` a `SyncVectorEnv` of single envs, `native` the native vector env "
            "(`lidar-nav train`'s on the analytic backend; the oracle's computed by the env "
            "itself).",
            "",
        ]
    if solved:
        base = next((s.median_seconds for s in solved if s.engine == "stable-baselines3"), None)
        lines += [
            f"## Wall-clock until solved (oracle observation, success >= {SOLVED_SUCCESS})",
            "",
            "| engine | UTD | batch | seconds per seed | env steps per seed | median s | "
            "x faster than SB3 |",
            "|---|---:|---:|---|---|---:|---:|",
        ]
        for s in solved:
            faster = (
                f"{base / s.median_seconds:.1f}" if base is not None and s.median_seconds else "n/a"
            )
            lines.append(
                f"| {s.engine} | {s.utd_ratio:g} | {s.batch_size} | "
                f"{', '.join(_fmt(v) for v in s.seconds_to_solved)} | "
                f"{', '.join(_fmt(v) for v in s.steps_to_solved)} | {_fmt(s.median_seconds)} | "
                f"{faster} |"
            )
        lines += [
            "",
            f"At most {solved[0].max_steps:,} env steps per seed. stable-baselines3 trains the "
            "seeds one after the other, each timed alone; the engine trains them together, so "
            "each of its seeds is charged the wall time of the whole stack (evaluations "
            "included in both).",
        ]
    return "\n".join(lines) + "\n"


def main() -> int:
    import torch

    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run, print only")
    parser.add_argument("--parts", default="throughput,solved", help="throughput, solved")
    parser.add_argument("--setups", default="oracle,range-vae,image-vae", help=", ".join(SETUPS))
    parser.add_argument("--seeds", type=int, default=3, help="seeds (stacked in the engine)")
    parser.add_argument("--max-steps", type=int, default=20_000, help="solved: cap per seed")
    parser.add_argument("--rounds", type=int, default=2, help="throughput: median of rounds")
    parser.add_argument(
        "--engines",
        default=",".join(engine_configs()),
        help="throughput: the engine settings timed (comma-separated)",
    )
    parser.add_argument(
        "--vector-envs",
        default="sync",
        help="throughput: the engine's training envs, sync and/or native (comma-separated; "
        "native is skipped for setups without a native env)",
    )
    parser.add_argument(
        "--solved-engines",
        default="engine-fast,engine-sb3-settings",
        help="solved: the engine settings timed (comma-separated)",
    )
    parser.add_argument("--out", default=str(ROOT / "results" / "rl_engine"))
    args = parser.parse_args()
    parts = {p.strip() for p in args.parts.split(",")}
    setups = [s.strip() for s in args.setups.split(",")]
    engines = [e.strip() for e in args.solved_engines.split(",")]
    timed = [e.strip() for e in args.engines.split(",")]
    vector_envs = [v.strip() for v in args.vector_envs.split(",")]
    unknown = [s for s in setups if s not in SETUPS] + sorted(parts - {"throughput", "solved"})
    unknown += [e for e in engines + timed if e not in engine_configs()]
    unknown += [v for v in vector_envs if v not in VECTOR_ENVS]
    if unknown:
        parser.error(f"unknown setup(s), part(s) or engine(s) {unknown}")
    warmup, steps = (200, 200) if args.quick else (1000, 1000)
    configs = engine_configs()
    throughputs: list[Throughput] = []
    if "throughput" in parts:
        for setup in setups:
            # Rounds interleave the engines, so that load from others hits all of them alike.
            rounds: dict[str, list[Throughput]] = {}
            modes = [v for v in vector_envs if v == "sync" or vector_env_factory(setup, v)]
            for _ in range(args.rounds):
                rounds.setdefault("sb3", []).append(sb3_throughput(setup, warmup, steps))
                for name in timed:
                    for mode in modes:
                        rounds.setdefault(f"{name} {mode}", []).append(
                            engine_throughput(
                                setup, name, configs[name], args.seeds, warmup, steps, mode
                            )
                        )
            for measured in rounds.values():
                t = sorted(measured, key=lambda m: m.aggregate_steps_per_second)[
                    (len(measured) - 1) // 2
                ]
                throughputs.append(t)
                print(
                    f"{t.setup:10s} {t.engine:20s} {t.vector_env:6s} "
                    f"{t.steps_per_second:8.1f} steps/s per seed, "
                    f"{t.aggregate_steps_per_second:8.1f} aggregated",
                    flush=True,
                )
    solved: list[Solved] = []
    if "solved" in parts:
        max_steps = 4_000 if args.quick else args.max_steps
        solved.append(sb3_solved(args.seeds, max_steps))
        for name in engines:
            solved.append(engine_solved(name, configs[name], args.seeds, max_steps))
    command = command_line(__file__)
    table = markdown(throughputs, solved, command, args.seeds)
    print("\n" + table)
    if not args.quick:
        write_results(
            args.out,
            table,
            command,
            throughput=[asdict(t) for t in throughputs],
            solved=[asdict(s) for s in solved],
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
