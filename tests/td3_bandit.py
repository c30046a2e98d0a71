"""A one-step bandit for the TD3 engine's tests: every action ends the episode.

The observation is one constant feature; the reward is ``-|a - BEST_ACTION|^2`` (metres), so
the optimal deterministic action is known exactly.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

BEST_ACTION = np.array([1.0, -0.5], dtype=np.float32)


class Bandit(gym.Env):
    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    action_space = gym.spaces.Box(-2.0, 2.0, (2,), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.ones(1, dtype=np.float32), {}

    def step(self, action):
        reward = -float(np.sum((np.asarray(action) - BEST_ACTION) ** 2))
        return np.ones(1, dtype=np.float32), reward, True, False, {"event": "reached"}
