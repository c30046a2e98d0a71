"""TD3 training speed per setup: env steps/s while training, and where the time goes.

Usage::

    python speed/training_speed.py            # writes results/training_speed.{md,json}
    python speed/training_speed.py --quick    # fewer steps, prints only

For each setup of ``lidar-nav experiment`` (the same :class:`AgentConfig` as ``lidar-nav
train``: 4 vector envs, batch 256, one gradient update per env step, one torch thread) it
measures, after filling the replay buffer:

- *env*: a vector step of the bare envs (simulation and scan), per env step;
- *encoding*: what the frozen encoder adds to that step (latent setups);
- *update*: one TD3 gradient update (critic every update, actor every second);
- *training*: env steps per second of ``model.learn`` itself, everything included (policy
  inference, noise, replay buffer, updates). The end-to-end setups ("no pretraining" and the
  untrained image encoder) update too slowly to train for long here: their training rate is
  estimated from the parts.
"""

from __future__ import annotations

import argparse
import datetime as dt
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

import lidar_nav_envs  # noqa: F401

from _record import command_line, machine, write_results

ROOT = Path(__file__).resolve().parents[1]

SETUPS = {  # the names of lidar-nav experiment, plus the end-to-end image encoder
    "range-vae": {"observation": "latent", "encoder": "range-vae-simple-k16"},
    "image-vae": {"observation": "latent", "encoder": "image-vae-simple-k16"},
    "oracle-observation": {"observation": "oracle", "encoder": None},
    "no-pretraining": {"observation": "range-encoder", "encoder": None},
    "image-end-to-end": {"observation": "image-encoder", "encoder": None},
}
END_TO_END = {"range-encoder", "image-encoder"}


@dataclass
class SetupSpeed:
    setup: str
    env_ms_per_step: float
    encoding_ms_per_step: float
    update_ms: float
    training_steps_per_second: float
    training_measured: bool


def _per_env_step_ms(venv, vector_steps: int) -> float:
    actions = np.zeros((venv.num_envs, 2), dtype=np.float32)
    rng = np.random.default_rng(0)
    venv.reset()
    start = time.perf_counter()
    for _ in range(vector_steps):
        actions[:] = rng.uniform(-0.5, 0.5, size=actions.shape)
        venv.step(actions)
    return (time.perf_counter() - start) * 1e3 / (vector_steps * venv.num_envs)


def measure(setup: str, overrides: dict, *, quick: bool) -> SetupSpeed:
    import torch

    from lidar_nav_envs.rl import AgentConfig, build_agent, make_vec_env

    torch.set_num_threads(1)
    fill = 300 if quick else 1000
    config = replace(AgentConfig(goal_in_observation=True, learning_starts=fill), **overrides)
    venv = make_vec_env(config)
    inner = getattr(venv, "venv", None) if config.observation == "latent" else None
    vector_steps = 25 if quick else 100
    total_ms = _per_env_step_ms(venv, vector_steps)
    env_ms = _per_env_step_ms(inner, vector_steps) if inner is not None else total_ms
    agent = build_agent(config, venv)
    agent.learn(total_timesteps=fill)  # fills the replay buffer; no update yet
    updates = 3 if config.observation in END_TO_END else (50 if quick else 300)
    agent.train(gradient_steps=2, batch_size=config.batch_size)  # warm-up
    start = time.perf_counter()
    agent.train(gradient_steps=updates, batch_size=config.batch_size)
    update_ms = (time.perf_counter() - start) * 1e3 / updates
    measured = config.observation not in END_TO_END
    if measured:
        steps = 400 if quick else 2000
        start = time.perf_counter()
        agent.learn(total_timesteps=steps, reset_num_timesteps=False)
        rate = steps / (time.perf_counter() - start)
    else:  # one update per env step, as in training
        rate = 1e3 / (total_ms + update_ms)
    venv.close()
    return SetupSpeed(setup, env_ms, total_ms - env_ms, update_ms, rate, measured)


def markdown(results: list[SetupSpeed], command: str) -> str:
    lines = [
        f"# TD3 training speed ({dt.date.today().isoformat()})",
        "",
        f"Machine: {machine()}. Command: `{command}`.",
        "SimpleRoom-v0, analytic backend, goal in the observation, 4 vector envs, batch 256, one "
        "gradient update per env step, one torch thread; encoders in bf16.",
        "",
        "| setup | env ms/step | encoding ms/step | update ms | training env steps/s |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in results:
        rate = f"{r.training_steps_per_second:,.1f}" + ("" if r.training_measured else " (est.)")
        lines.append(
            f"| {r.setup} | {r.env_ms_per_step:.3f} | {r.encoding_ms_per_step:.3f} | "
            f"{r.update_ms:,.1f} | {rate} |"
        )
    lines += [
        "",
        "Per env step, training costs env + encoding + one update + policy inference and "
        "buffer handling (the rest of the measured rate). (est.): estimated as "
        "1 / (env + encoding + update) for the end-to-end setups, whose slow updates make a "
        "measured run impractically long here.",
    ]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short run, print only")
    parser.add_argument("--setups", help="comma-separated subset of: " + ", ".join(SETUPS))
    parser.add_argument("--out", default=str(ROOT / "results" / "training_speed"))
    args = parser.parse_args()
    names = [s.strip() for s in args.setups.split(",")] if args.setups else list(SETUPS)
    unknown = [n for n in names if n not in SETUPS]
    if unknown:
        parser.error(f"unknown setup(s) {unknown}; choose from {list(SETUPS)}")
    results = []
    for name in names:
        result = measure(name, SETUPS[name], quick=args.quick)
        results.append(result)
        print(
            f"{name:38s} env {result.env_ms_per_step:6.3f} ms  encode "
            f"{result.encoding_ms_per_step:6.3f} ms  update {result.update_ms:8.1f} ms  "
            f"training {result.training_steps_per_second:8.1f} steps/s",
            flush=True,
        )
    command = command_line(__file__)
    table = markdown(results, command)
    print("\n" + table)
    if not args.quick:
        write_results(args.out, table, command, results=[asdict(r) for r in results])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
