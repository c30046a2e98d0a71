"""Train TD3 on SimpleRoom-v0 on a bundled encoder's latent alone, in plain stable-baselines3.

    python examples/train_td3.py --steps 30000

The paper's agent written out so that every piece is visible: one env, one update per step,
batch 256 (``lidar-nav train --engine sb3 --num-envs 1 --gradient-steps 1 --batch-size 256`` trains
the same). ``lidar-nav train`` adds vector envs with batched encoding, per-epoch evaluation
beside the reference agents, resumable runs, a learning-curve plot and, by default, the fast
batched engine (8 envs, batch 128, update-to-data ratio 0.5). The default encoder,
``range-vae-simple-k16-small-objects-x20``, is one of the three bundled encoders whose latent
carries the target pole.

The trained policy then plays ``--eval-episodes`` episodes (default 100), episode ``i`` reset
with seed ``10,000 + i``: the rooms and start poses of ``lidar-nav train``'s evaluations and of
``lidar-nav evaluate``, none of them a training episode (training resets from ``--seed``), with
the reference agents on the same episodes. 20 episodes give a rate within about +-0.2 (95 %),
too wide to tell one budget from another. Runtime and expected result: docs/training.md.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise

import lidar_nav_envs  # noqa: F401  (registers the ids)
from lidar_nav_envs.agents import policy_agent
from lidar_nav_envs.episodes import Evaluation, evaluate, evaluate_references
from lidar_nav_envs.experiment.reporting import REFERENCE_NAMES

EVAL_SEED = 10_000
"""Episode ``i`` of the evaluation is reset with seed ``EVAL_SEED + i`` (as lidar-nav train's)."""


def main(argv: Sequence[str] | None = None) -> Evaluation:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30_000, help="env steps of training")
    parser.add_argument("--encoder", default="range-vae-simple-k16-small-objects-x20")
    parser.add_argument("--seed", type=int, default=0, help="the agent's and training's seed")
    parser.add_argument(
        "--eval-episodes", type=int, default=100, help="seeded evaluation episodes (default 100)"
    )
    args = parser.parse_args(argv)

    # The observation is the frozen encoder's latent (posterior mean) of the scan.
    env = gym.make("SimpleRoom-v0", observation="latent", encoder=args.encoder, backend="analytic")
    eval_env = gym.make(
        "SimpleRoom-v0", observation="latent", encoder=args.encoder, backend="analytic"
    )

    # The paper's agent: TD3, actor and critic with two dense layers of 128 units.
    model = TD3(
        "MlpPolicy",
        env,
        learning_rate=1e-3,
        batch_size=256,
        learning_starts=1_000,
        # in TD3's scaled action units: the +-2 m box maps to +-1, so 0.6 is 1.2 m
        action_noise=NormalActionNoise(np.zeros(2), np.full(2, 0.6)),
        policy_kwargs={"net_arch": [128, 128]},
        seed=args.seed,
        verbose=1,
    )
    model.learn(total_timesteps=args.steps, progress_bar=True)

    # The deterministic policy on seeded episodes no training episode was (SB3's own
    # evaluate_policy would play on from one reset: other episodes at every call).
    episodes = args.eval_episodes
    played = evaluate(policy_agent(model), eval_env, episodes=episodes, seed=EVAL_SEED)
    low, high = played.rate_interval("reached")
    print(
        f"success rate over {episodes} episodes (seeds {EVAL_SEED:,}-{EVAL_SEED + episodes - 1:,})"
        f": {played.success_rate:.2f} [{low:.2f}, {high:.2f}] (95 % Wilson interval)"
    )
    scan_env = gym.make("SimpleRoom-v0", backend="analytic")  # the pole-blind walker reads scans
    references = evaluate_references(scan_env, episodes=episodes, seed=EVAL_SEED)
    print(
        "reference agents on the same episodes: "
        + ", ".join(
            f"{REFERENCE_NAMES[name]} {reference.success_rate:.2f}"
            for name, reference in references.items()
        )
    )
    return played


if __name__ == "__main__":
    main()
