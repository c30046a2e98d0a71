"""Reference agents and the seeded evaluation every learned agent is compared with.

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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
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


@dataclass(frozen=True)
class Episode:
    """One played episode: the seed its env was reset with, the summed reward, how it ended
    (``"reached"``, ``"collision"`` or ``"timeout"``) and its number of targets (env steps)."""

    seed: int
    reward: float
    outcome: str
    targets: int


def play_episodes(
    act: Callable[[list[int], list[Any]], Any],
    envs: Sequence[gym.Env],
    seeds: Sequence[int],
    *,
    watch: Callable[[int, gym.Env], None] | None = None,
) -> list[Episode]:
    """The one episode loop: env ``i`` plays one episode from ``reset(seed=seeds[i])``, all
    stepped together until each has ended.

    ``act(indices, observations)`` returns the actions (a sequence or an array, in the order of
    ``indices``) of the envs still playing, given their latest observations: one call per step
    for all of them, so a batched policy encodes and acts on them in one batch.
    ``watch(i, env)``, if given, is called after env ``i``'s reset and after each of its steps
    (to render a frame, say).
    """
    if len(envs) != len(seeds):
        raise ValueError(f"play_episodes needs one seed per env, got {len(seeds)} for {len(envs)}")
    observations = []
    for i, (env, seed) in enumerate(zip(envs, seeds, strict=True)):
        observations.append(env.reset(seed=int(seed))[0])
        if watch is not None:
            watch(i, env)
    rewards, targets = [0.0] * len(envs), [0] * len(envs)
    outcomes = ["timeout"] * len(envs)
    active = list(range(len(envs)))
    while active:
        actions = act(active, [observations[i] for i in active])
        still = []
        for i, action in zip(active, actions, strict=True):
            obs, reward, terminated, truncated, info = envs[i].step(action)
            rewards[i] += float(reward)
            targets[i] += 1
            if watch is not None:
                watch(i, envs[i])
            if terminated:
                outcomes[i] = info["event"]
            elif not truncated:
                observations[i] = obs
                still.append(i)
        active = still
    return [Episode(int(seed), rewards[i], outcomes[i], targets[i]) for i, seed in enumerate(seeds)]


@dataclass(frozen=True)
class Evaluation:
    """Outcomes of seeded evaluation episodes.

    Attributes:
        agent: who played; episodes: how many; seed: episode ``i`` was reset with ``seed + i``.
        mean_reward, success_rate: over the episodes; outcomes: per episode ``"reached"``,
        ``"collision"`` or ``"timeout"``; max_targets: the episode limit used; targets: per
        episode, the targets proposed (env steps).
    """

    agent: str
    episodes: int
    seed: int
    mean_reward: float
    success_rate: float
    outcomes: tuple[str, ...] = field(default_factory=tuple)
    max_targets: int = 0
    targets: tuple[int, ...] = field(default_factory=tuple)

    @property
    def collision_rate(self) -> float:
        return self.outcomes.count("collision") / max(len(self.outcomes), 1)

    @classmethod
    def of(cls, played: Sequence[Episode], *, agent: str, max_targets: int = 0) -> Evaluation:
        """The evaluation of ``played`` (reset with consecutive seeds from the first)."""
        outcomes = tuple(e.outcome for e in played)
        return cls(
            agent=agent,
            episodes=len(played),
            seed=played[0].seed if played else 0,
            mean_reward=float(np.mean([e.reward for e in played])) if played else 0.0,
            success_rate=outcomes.count("reached") / max(len(played), 1),
            outcomes=outcomes,
            max_targets=max_targets,
            targets=tuple(e.targets for e in played),
        )


def evaluate(
    agent: Callable[..., np.ndarray],
    env: gym.Env,
    *,
    episodes: int = 20,
    seed: int = 10_000,
    name: str | None = None,
    watch: Callable[[int, gym.Env], None] | None = None,
) -> Evaluation:
    """Play ``episodes`` episodes, episode ``i`` reset with ``seed + i``; agent ``reset`` too.

    ``agent(observation, env)`` returns an action; an SB3 model works through
    :func:`policy_agent`. The same ``seed`` gives every agent the same rooms and start poses.
    ``watch(i, env)`` is called after episode ``i``'s reset and after each of its steps.
    """
    played = []
    for episode in range(episodes):
        if hasattr(agent, "reset"):
            agent.reset(seed + episode)
        played += play_episodes(
            lambda _indices, observations: [agent(observations[0], env)],
            [env],
            [seed + episode],
            watch=None if watch is None else (lambda _i, e, k=episode: watch(k, e)),
        )
    task = getattr(env.unwrapped, "task", None)
    return Evaluation.of(
        played,
        agent=name or getattr(agent, "name", type(agent).__name__),
        max_targets=int(getattr(task, "max_targets", 0)),
    )


EVALUATION_COLUMNS = (
    "epoch",
    "steps",
    "mean_reward",
    "success_rate",
    "collision_rate",
    "wall_seconds",
    "steps_per_second",
)
"""The columns of every training run's ``evaluations.csv`` (both engines), one row per epoch."""


def evaluation_row(
    *,
    epoch: int,
    steps: int,
    mean_reward: float,
    success_rate: float,
    collision_rate: float,
    wall_seconds: float,
    steps_per_second: float,
) -> dict[str, Any]:
    """One epoch's row of ``evaluations.csv``: after ``steps`` env steps, the evaluation's
    figures (rates in [0, 1]) and the run's wall-clock time and speed so far."""
    return {
        "epoch": epoch,
        "steps": steps,
        "mean_reward": f"{mean_reward:.4f}",
        "success_rate": f"{success_rate:.4f}",
        "collision_rate": f"{collision_rate:.4f}",
        "wall_seconds": f"{wall_seconds:.1f}",
        "steps_per_second": f"{steps_per_second:.1f}",
    }


def policy_agent(model: Any, name: str = "agent") -> Callable[..., np.ndarray]:
    """An SB3-style model (``predict(obs, deterministic=True)``) as an evaluation agent."""

    def act(observation: Any, env: gym.Env | None = None) -> np.ndarray:
        action, _ = model.predict(observation, deterministic=True)
        return action

    act.name = name  # type: ignore[attr-defined]
    return act
