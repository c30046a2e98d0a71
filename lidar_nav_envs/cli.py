"""``lidar-nav``: thin command-line faces over the library (nothing imports this module)."""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from lidar_nav_envs.io import write_gif


def _rollout(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import lidar_nav_envs  # noqa: F401  (registers the ids)

    env = gym.make(args.env, backend=args.backend, render_mode="rgb_array")
    env.action_space.seed(args.seed)
    events: Counter[str] = Counter()
    frames: list[np.ndarray] = []
    for episode in range(args.episodes):
        _, info = env.reset(seed=args.seed + episode)
        if episode == 0:
            frames.append(env.render())
        done = False
        steps = 0
        while not done:
            _obs, _reward, terminated, truncated, info = env.step(env.action_space.sample())
            steps += 1
            done = terminated or truncated
            if episode == 0:
                frames.append(env.render())
        outcome = info["event"] if terminated else "timeout"
        events[outcome] += 1
        print(
            f"episode {episode:3d}: {outcome:9s} after {steps:2d} targets "
            f"(room {env.unwrapped.world.size[0]:.1f} m x {env.unwrapped.world.size[1]:.1f} m)"
        )
    env.close()
    total = sum(events.values())
    print(
        f"\nrandom policy on {args.env} ({args.backend}), {total} episodes: "
        + ", ".join(f"{k} {v / total:.0%}" for k, v in sorted(events.items()))
    )
    path = write_gif(Path(args.output), frames, fps=2)
    print(f"first episode rendered to {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lidar-nav", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    rollout = commands.add_parser(
        "rollout", help="run random-policy episodes, print their outcomes, render the first"
    )
    rollout.add_argument("--env", default="SimpleRoom-v0")
    rollout.add_argument("--backend", default="pybullet", choices=["pybullet", "analytic"])
    rollout.add_argument("--episodes", type=int, default=20)
    rollout.add_argument("--seed", type=int, default=0)
    rollout.add_argument("--output", default="outputs/rollout.gif")
    rollout.set_defaults(run=_rollout)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.run(args))


if __name__ == "__main__":
    sys.exit(main())
