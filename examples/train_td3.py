"""Train TD3 on SimpleRoom-v0 on a bundled encoder's latent alone, in plain stable-baselines3.

    python examples/train_td3.py --steps 30000

The paper's agent written out so that every piece is visible: one env, one update per step,
batch 256 (``lidar-nav train --engine sb3 --num-envs 1 --gradient-steps 1 --batch-size 256`` trains
the same). ``lidar-nav train`` adds vector envs with batched encoding, per-epoch evaluation
beside the reference agents, resumable runs, a learning-curve plot and, by default, the fast
batched engine (8 envs, batch 128, update-to-data ratio 0.5). The default encoder,
``range-vae-simple-k16-small-objects-x20``, is one of the three bundled encoders whose latent
carries the target pole. Runtime and expected result: docs/training.md.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import TD3
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.noise import NormalActionNoise

import lidar_nav_envs  # noqa: F401  (registers the ids)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--encoder", default="range-vae-simple-k16-small-objects-x20")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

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

    eval_env.reset(seed=10_000)
    rewards, _ = evaluate_policy(model, eval_env, n_eval_episodes=20, return_episode_rewards=True)
    success = np.mean(np.array(rewards) > 0)  # the only positive reward is reaching the pole
    print(f"success rate over 20 episodes: {success:.2f}")


if __name__ == "__main__":
    main()
