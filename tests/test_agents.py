"""Reference agents: the oracle's ceiling, the pole-blind floor without privileged state, and
the oracle observation against an independent computation."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import env_in, room_world
from lidar_nav_envs.wrappers import OracleObservation

import lidar_nav_envs  # noqa: F401
from lidar_nav_envs.agents import PoleBlindWalker, ScriptedOracle, make_reference_agent
from lidar_nav_envs.episodes import evaluate


def test_scripted_oracle_reaches_the_pole_in_at_least_95_percent():
    env = gym.make("SimpleRoom-v0", backend="analytic")
    result = evaluate(ScriptedOracle(), env, episodes=100, seed=123)
    assert result.success_rate >= 0.95


class NoPrivilegedState(gym.Wrapper):
    """Hides the world, the pose and every privileged info field from the agent."""

    PRIVILEGED = ("robot_pose", "target_position", "target_relative", "target_gap", "room_seed")

    def _strip(self, info):
        return {k: v for k, v in info.items() if k not in self.PRIVILEGED}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, self._strip(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._strip(info)

    @property
    def unwrapped(self):
        raise AssertionError("the pole-blind walker must not reach the env")


def test_pole_blind_walker_needs_no_privileged_state():
    env = gym.make("SimpleRoom-v0", backend="analytic")
    lidar = env.unwrapped.lidar
    plain = evaluate(PoleBlindWalker(lidar), env, episodes=30, seed=5)
    hidden = NoPrivilegedState(gym.make("SimpleRoom-v0", backend="analytic"))
    walker = PoleBlindWalker(lidar)
    outcomes = []
    for episode in range(30):
        obs, _ = hidden.reset(seed=5 + episode)
        walker.reset(5 + episode)
        done = False
        while not done:
            obs, _, terminated, truncated, info = hidden.step(walker(obs, None))
            done = terminated or truncated
        outcomes.append(info["event"] if terminated else "timeout")
    assert tuple(outcomes) == plain.outcomes


def test_pole_blind_is_a_floor_between_random_and_oracle():
    env = gym.make("SimpleRoom-v0", backend="analytic")
    rates = {
        name: evaluate(make_reference_agent(name, env), env, episodes=60, seed=1).success_rate
        for name in ("random", "pole-blind", "scripted-oracle")
    }
    assert rates["random"] < rates["pole-blind"] < rates["scripted-oracle"]
    assert 0.15 <= rates["pole-blind"] <= 0.5  # ~0.3 with the default 20 targets


def test_pole_blind_safety_check_uses_scan_points():
    walker = PoleBlindWalker(env_in(room_world(), (1.0, 2.0, 0.0), "analytic").lidar)
    scan = np.full(1080, 5.0, dtype=np.float32)
    forward = int(np.argmin(np.abs(walker.lidar.beam_angles)))
    scan[forward] = 1.0  # an obstacle point 1 m straight ahead
    safe = walker.safe(scan, np.array([[2.0, 0.0], [0.5, 0.0], [0.0, 2.0]]))
    assert list(safe) == [False, True, True]


def test_oracle_observation_matches_hand_computation(backend):
    world = room_world(circles=[(4.0, 3.0, 0.1)])
    env = OracleObservation(env_in(world, (1.0, 2.0, math.pi / 2), backend))
    obs = env.observation(None)
    # Target (4, 3) seen from (1, 2) facing +y: forward = +y, left = -x.
    np.testing.assert_allclose(obs[:2], [1.0, -3.0], atol=1e-6)
    # Free distances along robot directions 0, 90, 180, 270 deg = world +y, -x, -y, +x.
    np.testing.assert_allclose(obs[[2, 4, 6, 8]], [2.0, 1.0, 2.0, 5.0], atol=1e-6)
    assert env.observation_space.contains(obs)


def test_oracle_observation_passes_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("ClutteredRoom-v0", backend="analytic", observation="oracle")
    check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)


def test_unknown_reference_agent():
    env = gym.make("SimpleRoom-v0", backend="analytic")
    with pytest.raises(ValueError, match="pole-blind"):
        make_reference_agent("walker", env)


def test_cli_rollout_plays_a_reference_agent(tmp_path, capsys):
    from lidar_nav_envs.cli import main

    out = tmp_path / "oracle.gif"
    args = ["rollout", "--agent", "scripted-oracle", "--backend", "analytic", "--episodes", "3"]
    assert main([*args, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "scripted-oracle agent on SimpleRoom-v0 (analytic), 3 episodes: reached 100%" in printed
    assert out.exists()
