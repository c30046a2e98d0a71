"""One stacked TD3 update of the batched engine, timed in variants: how its update was chosen.

Usage::

    python speed/td3_update.py              # writes results/td3_update.{md,json}
    python speed/td3_update.py --compile    # also torch.compile (about a minute to compile)

In one process, one torch thread, fp32, random minibatches (the update's cost does not depend
on the data): ``lidar_nav_envs.td3.StackedTD3.train`` with its fused Adam (the engine's), the
same with ``foreach`` Adam (the engine before), and with ``--compile`` the critic loss under
``torch.compile`` (inductor; its first call is timed apart). Variants alternate over rounds and
the median is kept, so load from other processes hits them alike. Per update of all seeds, and
per seed: a TD3 update at batch 128 with 2 x 128 networks is about 60 MFLOP per seed.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from _record import command_line, machine, write_results

ROOT = Path(__file__).resolve().parents[1]
OBSERVATION_DIM = 16  # a k = 16 latent


def learner(seeds: int, adam: str):
    import torch

    from lidar_nav_envs.td3 import TD3Config
    from lidar_nav_envs.td3.learner import StackedTD3

    generators = [torch.Generator().manual_seed(k) for k in range(seeds)]
    td3 = StackedTD3(OBSERVATION_DIM, 2, TD3Config(), generators)
    if adam == "foreach":
        lr = td3.config.learning_rate
        td3.actor_optimizer = torch.optim.Adam(td3.actor.parameters, lr=lr, foreach=True)
        td3.critic_optimizer = torch.optim.Adam(td3.critic.parameters, lr=lr, foreach=True)
    return td3


def batches(updates: int, seeds: int, batch: int):
    import torch

    from lidar_nav_envs.td3.learner import Batches

    def shaped(*tail):
        return torch.randn(updates, seeds, batch, *tail)

    return Batches(
        observations=shaped(OBSERVATION_DIM),
        actions=shaped(2).clamp(-1, 1),
        rewards=shaped(1).clamp(0, 1),
        next_observations=shaped(OBSERVATION_DIM),
        dones=torch.zeros(updates, seeds, batch, 1),
        noise=shaped(2) * 0.2,
    )


def time_eager(td3, data, calls: int) -> float:
    """Seconds per update of all seeds."""
    td3.train(data)  # warm-up
    start = time.perf_counter()
    for _ in range(calls):
        td3.train(data)
    return (time.perf_counter() - start) / (calls * data.observations.shape[0])


def critic_step(td3, compile: bool):
    """The critic half of the engine's update (``StackedTD3.critic_loss``, backward, Adam
    step), the loss eager or under torch.compile."""
    import torch

    loss = torch.compile(td3.critic_loss) if compile else td3.critic_loss

    def step(data, u):
        td3.critic_optimizer.zero_grad(set_to_none=True)
        loss(
            data.observations[u],
            data.actions[u],
            data.rewards[u],
            data.next_observations[u],
            data.dones[u],
            data.noise[u],
        ).backward()
        td3.critic_optimizer.step()

    return step


def time_critic(step, data, calls: int) -> float:
    """Seconds per critic step of all seeds."""
    start = time.perf_counter()
    for _ in range(calls):
        for u in range(data.observations.shape[0]):
            step(data, u)
    return (time.perf_counter() - start) / (calls * data.observations.shape[0])


def main() -> int:
    import torch

    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeds stacked")
    parser.add_argument("--batch-size", type=int, default=128, help="minibatch per seed")
    parser.add_argument("--rounds", type=int, default=5, help="median of this many rounds")
    parser.add_argument("--calls", type=int, default=25, help="train() calls per round")
    parser.add_argument("--compile", action="store_true", help="also time torch.compile")
    parser.add_argument("--out", default=str(ROOT / "results" / "td3_update"))
    args = parser.parse_args()
    for name in ("seeds", "batch_size", "rounds", "calls"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be at least 1")
    data = batches(4, args.seeds, args.batch_size)  # the engine's 4 updates per call
    variants = {"fused Adam (the engine)": learner(args.seeds, "fused")}
    variants["foreach Adam"] = learner(args.seeds, "foreach")
    critic_variants = {}
    first_call_s = None
    if args.compile:
        critic_variants["critic step, eager"] = critic_step(learner(args.seeds, "fused"), False)
        compiled = critic_step(learner(args.seeds, "fused"), True)
        start = time.perf_counter()
        compiled(data, 0)
        first_call_s = time.perf_counter() - start
        critic_variants["critic step, torch.compile"] = compiled
    seconds: dict[str, list[float]] = {name: [] for name in [*variants, *critic_variants]}
    for _ in range(args.rounds):
        for name, td3 in variants.items():
            seconds[name].append(time_eager(td3, data, args.calls))
        for name, step in critic_variants.items():
            seconds[name].append(time_critic(step, data, args.calls))
    ms = {name: statistics.median(values) * 1e3 for name, values in seconds.items()}
    command = command_line(__file__)
    lines = [
        f"# One stacked TD3 update ({args.seeds} seeds, batch {args.batch_size})",
        "",
        f"Machine: {machine()}. Command: `{command}`. One torch thread, fp32, median of "
        f"{args.rounds} interleaved rounds of {args.calls} calls x 4 updates.",
        "",
        "| variant | ms per update of all seeds | ms per seed |",
        "|---|---:|---:|",
    ]
    lines += [f"| {name} | {v:.2f} | {v / args.seeds:.2f} |" for name, v in ms.items()]
    if first_call_s is not None:
        lines += ["", f"torch.compile's first call (compilation): {first_call_s:.1f} s."]
    table = "\n".join(lines) + "\n"
    print(table)
    write_results(args.out, table, command, ms_per_update=ms, compile_first_call_s=first_call_s)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
