"""The training envs of a stack: one vector env per seed, stepped as one batch of sub-envs.

Each seed gets its own vector env (``SAME_STEP`` autoreset: an episode that ends is reset in
the same step, its last observation in ``info["final_obs"]``), so that a seed's episodes (the
sensor noise of a native vector env included, which one generator draws for all of its
sub-envs) depend on that seed's own env seeds only: a seed trains the same alone and stacked.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

VectorEnvFactory = Callable[[int], gym.vector.VectorEnv]
"""``make_vector_env(num_envs)`` -> a vector env of ``num_envs`` sub-envs with ``SAME_STEP``
autoreset."""


def sync_vector_env(make_env: Callable[[], gym.Env]) -> VectorEnvFactory:
    """The default: gymnasium's ``SyncVectorEnv`` of ``make_env`` envs (``SAME_STEP``)."""

    def make(num_envs: int) -> gym.vector.VectorEnv:
        return gym.vector.SyncVectorEnv(
            [make_env] * num_envs, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
        )

    return make


def unbatched(batch: Any, count: int) -> list[Any]:
    """A vector env's batched observation (an array, or a dict of arrays) as one per env."""
    if isinstance(batch, dict):
        return [{key: value[i] for key, value in batch.items()} for i in range(count)]
    return list(batch)


class StackEnvs:
    """``seeds`` vector envs of ``num_envs`` sub-envs each; sub-env ``k * num_envs + j`` of the
    stack is env ``j`` of seed ``k``.

    Args:
        make_vector_env: builds one seed's vector env (see :data:`VectorEnvFactory`).
        seeds: how many seeds (vector envs).
        num_envs: sub-envs per seed.
    """

    def __init__(self, make_vector_env: VectorEnvFactory, seeds: int, num_envs: int) -> None:
        self.num_envs = num_envs
        self.envs: list[gym.vector.VectorEnv] = []
        try:
            for _ in range(seeds):
                self.envs.append(make_vector_env(num_envs))
                mode = self.envs[-1].metadata.get("autoreset_mode")
                if mode is not gym.vector.AutoresetMode.SAME_STEP:
                    raise ValueError(
                        f"the TD3 engine steps vector envs with SAME_STEP autoreset, got {mode}"
                    )
        except Exception:
            self.close()
            raise

    def reset(self, seeds: Sequence[int]) -> list[Any]:
        """Reset sub-env ``i`` of the stack with ``seeds[i]``; its first observations."""
        n = self.num_envs
        out: list[Any] = []
        for k, env in enumerate(self.envs):
            batch, _ = env.reset(seed=list(seeds[k * n : (k + 1) * n]))
            out += unbatched(batch, n)
        return out

    def step(
        self, actions: np.ndarray
    ) -> tuple[list[Any], np.ndarray, np.ndarray, np.ndarray, list[Any]]:
        """Step every sub-env with its row of ``actions`` ``(seeds * num_envs, action_dim)``.

        Returns the observations (an ended episode's replaced by the next episode's first),
        rewards, terminations, truncations and the ended episodes' last observations (``None``
        for the sub-envs still playing), one per sub-env of the stack.
        """
        n = self.num_envs
        observations: list[Any] = []
        rewards, terminated, truncated, finals = [], [], [], []
        for k, env in enumerate(self.envs):
            batch, reward, term, trunc, info = env.step(actions[k * n : (k + 1) * n])
            observations += unbatched(batch, n)
            rewards.append(reward)
            terminated.append(term)
            truncated.append(trunc)
            finals += list(info["final_obs"]) if "final_obs" in info else [None] * n
        return (
            observations,
            np.concatenate(rewards),
            np.concatenate(terminated),
            np.concatenate(truncated),
            finals,
        )

    def close(self) -> None:
        for env in self.envs:
            env.close()
