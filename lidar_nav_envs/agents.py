"""The reference agents every learned agent is compared with (their evaluation:
:mod:`lidar_nav_envs.episodes`).

A success rate means little on its own: a pole-blind walker that only avoids walls already
reaches the pole by chance fairly often. Every evaluation therefore reports, on the same seeded
episodes and with the same episode limit:

- ``random``: uniform actions (the floor of floors);
- ``pole-blind``: collision-free moves chosen from the scan alone, ignoring the pole (the floor
  any learned agent must clearly beat);
- ``scripted-oracle``: straight collision-free moves towards the pole, planned from privileged
  state (the world geometry and the robot pose): the practical ceiling.

Agents are callables ``agent(observation, env) -> action`` with ``reset(seed)``; only the oracle
reads ``env`` (through the documented :attr:`~lidar_nav_envs.envs.LidarNavEnv.world` and
:attr:`~lidar_nav_envs.envs.LidarNavEnv.robot_pose` accessors).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from lidar_nav_envs.geometry import NO_HIT, ray_cast, to_world_frame
from lidar_nav_envs.sensor import LidarConfig

REFERENCE_AGENTS = ("random", "pole-blind", "scripted-oracle")


def _scan_of(observation: Any) -> np.ndarray:
    if isinstance(observation, dict):
        if "scan" not in observation:
            raise TypeError("the pole-blind walker needs the raw scan (observation 'scan')")
        return np.asarray(observation["scan"], dtype=np.float64)
    return np.asarray(observation, dtype=np.float64)


def _box_limited(direction: np.ndarray, length: float, limit: float) -> np.ndarray:
    """``direction * length``, shortened so that both coordinates stay within ``limit``."""
    largest = np.max(np.abs(direction))
    return direction * min(length, limit / largest if largest > 0 else length)


class RandomAgent:
    """Uniform actions in ``[-limit, limit]^2``."""

    name = "random"

    def __init__(self, limit: float = 2.0) -> None:
        self.limit = limit
        self.rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, observation: Any, env: gym.Env | None = None) -> np.ndarray:
        return self.rng.uniform(-self.limit, self.limit, size=2).astype(np.float32)


class PoleBlindWalker:
    """Collision-free moves chosen from the scan alone; the pole is never looked for.

    Each step draws ``candidates`` targets uniformly in the action box and keeps those whose
    straight path stays at least ``robot_radius + margin`` from every scan end point (beam end
    points are the obstacle points the robot can see; invalid beams are ignored). Of the safe
    ones it takes the longest (exploring the room); if none is safe, a short random move.

    Args:
        lidar: the sensor that made the scans (beam angles and mount).
        robot_radius, limit: as the env's task.
        margin: extra clearance to scan points (metres). Small on purpose: the walker treats
            the pole like any obstacle but, as a pole-blind agent would, may pass close enough
            by it to reach it by chance (about 30 % of SimpleRoom episodes with 20 targets,
            45 % with 50).
    """

    name = "pole-blind"

    def __init__(
        self,
        lidar: LidarConfig,
        *,
        robot_radius: float = 0.18,
        limit: float = 2.0,
        margin: float = 0.02,
        candidates: int = 32,
    ) -> None:
        self.lidar = lidar
        self.clearance = robot_radius + margin
        self.limit = limit
        self.candidates = candidates
        self.rng = np.random.default_rng()
        self._directions = lidar.beam_directions
        self._mount = np.array([lidar.mount_x, lidar.mount_y])

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def safe(self, scan: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Which ``targets`` ``(K, 2)`` (robot frame) have a path clear of the scan points."""
        valid = scan > 0
        points = self._directions[valid] * scan[valid, None] + self._mount  # (P, 2)
        length_sq = np.maximum(np.sum(targets**2, axis=1), 1e-12)  # (K,)
        t = np.clip(points @ targets.T / length_sq, 0.0, 1.0)  # (P, K)
        closest_x = t * targets[None, :, 0] - points[:, None, 0]
        closest_y = t * targets[None, :, 1] - points[:, None, 1]
        distance_sq = closest_x**2 + closest_y**2
        return np.all(distance_sq > self.clearance**2, axis=0)

    def __call__(self, observation: Any, env: gym.Env | None = None) -> np.ndarray:
        scan = _scan_of(observation)
        targets = self.rng.uniform(-self.limit, self.limit, size=(self.candidates, 2))
        ok = self.safe(scan, targets)
        if not ok.any():
            return (self.rng.uniform(-1, 1, size=2) * 0.1).astype(np.float32)
        lengths = np.where(ok, np.hypot(targets[:, 0], targets[:, 1]), -1.0)
        return targets[int(np.argmax(lengths))].astype(np.float32)


class ScriptedOracle:
    """Straight collision-free moves towards the pole, from privileged state.

    Reads the env's world and robot pose (never the observation). If the straight path to the
    pole is free in configuration space, it moves along it as far as the action box allows
    (the pole is reached on the way when it is close enough); otherwise it takes the free
    candidate move that ends nearest the pole.
    """

    name = "scripted-oracle"

    def __init__(self, *, candidates: int = 64) -> None:
        self.candidates = candidates
        self.rng = np.random.default_rng()

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, observation: Any, env: gym.Env | None = None) -> np.ndarray:
        if env is None:
            raise TypeError("the scripted oracle needs the env (privileged state)")
        base = env.unwrapped
        world, pose, task = base.world, base.robot_pose, base.task
        from lidar_nav_envs.task import configuration_space

        space = configuration_space(world, task)
        limit = task.action_limit
        goal = world.target_position
        cos, sin = math.cos(pose[2]), math.sin(pose[2])
        offset = goal - pose[:2]
        relative = np.array([cos * offset[0] + sin * offset[1], -sin * offset[0] + cos * offset[1]])
        distance = float(np.hypot(*relative))
        direct = _box_limited(relative / max(distance, 1e-9), distance, limit)
        candidates = np.vstack([direct, self.rng.uniform(-limit, limit, (self.candidates, 2))])
        ends = to_world_frame(pose, candidates)
        deltas = ends - pose[:2]
        lengths = np.hypot(deltas[:, 0], deltas[:, 1])
        directions = deltas / np.maximum(lengths, 1e-12)[:, None]
        hit, piece = ray_cast(pose[:2], directions, space.primitives, float(lengths.max()) + 1.0)
        reaches = (piece != NO_HIT) & np.where(piece != NO_HIT, space.is_target[piece], False)
        free = (hit > lengths) | reaches
        if free[0]:
            return direct.astype(np.float32)
        score = np.where(reaches, -1.0, np.hypot(*(ends - goal).T))
        score = np.where(free, score, np.inf)
        return candidates[int(np.argmin(score))].astype(np.float32)


def make_reference_agent(name: str, env: gym.Env) -> Callable[..., np.ndarray]:
    """A reference agent for ``env`` by name (see :data:`REFERENCE_AGENTS`)."""
    base = env.unwrapped
    limit = float(getattr(getattr(base, "task", None), "action_limit", 2.0))
    if name == "random":
        return RandomAgent(limit)
    if name == "pole-blind":
        task = base.task
        return PoleBlindWalker(base.lidar, robot_radius=task.robot_radius, limit=limit)
    if name == "scripted-oracle":
        return ScriptedOracle()
    raise ValueError(f"unknown reference agent {name!r}; choose one of {REFERENCE_AGENTS}")


def policy_agent(model: Any, name: str = "agent") -> Callable[..., np.ndarray]:
    """An SB3-style model (``predict(obs, deterministic=True)``) as an evaluation agent."""

    def act(observation: Any, env: gym.Env | None = None) -> np.ndarray:
        action, _ = model.predict(observation, deterministic=True)
        return action

    act.name = name  # type: ignore[attr-defined]
    return act
