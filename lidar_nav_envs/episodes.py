"""The seeded evaluation every learned agent is compared with: one episode loop, one result.

:func:`play_episodes` is the one episode loop (evaluations of both engines, ``lidar-nav
evaluate`` and ``lidar-nav rollout`` play through it); :class:`Evaluation` is its one result
type, with the success, collision and timeout rates and their 95 % intervals (Wilson), the mean
targets per episode and its interval (a seeded bootstrap). :func:`evaluate` plays an agent on
seeded episodes (episode ``i`` reset with ``seed + i``); :func:`evaluate_references` plays the
reference agents of :mod:`lidar_nav_envs.agents` on the same episodes. :func:`evaluation_row`
is the one row of an ``evaluations.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from lidar_nav_envs import seeds
from lidar_nav_envs.agents import REFERENCE_AGENTS, make_reference_agent
from lidar_nav_envs.intervals import (
    BOOTSTRAP_RESAMPLES,
    DEFAULT_CONFIDENCE,
    bootstrap_mean_interval,
    wilson_interval,
)
from lidar_nav_envs.progress import track
from lidar_nav_envs.task import event_name

OUTCOMES = ("reached", "collision", "timeout")
"""How an episode ends: the pole reached (a success), a collision, or the episode limit (or the
end of a replay's coverage) first."""

RATES = {"success": "reached", "collision": "collision", "timeout": "timeout"}
"""The rates an evaluation reports -> the outcome each counts."""


@dataclass(frozen=True)
class Episode:
    """One played episode: the seed its env was reset with, the summed reward, how it ended
    (``"reached"``, ``"collision"`` or ``"timeout"``) and its number of targets (env steps)."""

    seed: int
    reward: float
    outcome: str
    targets: int


Watch = Callable[[int, gym.Env], None]
"""``watch(i, env)``: called after episode ``i``'s reset and after each of its steps."""

Ended = Callable[[int, Episode], None]
"""``ended(i, episode)``: called as soon as episode ``i`` has ended, with how it ended."""


def play_episodes(
    act: Callable[[list[int], list[Any]], Any],
    envs: Sequence[gym.Env],
    seeds: Sequence[int],
    *,
    watch: Watch | None = None,
    ended: Ended | None = None,
) -> list[Episode]:
    """The one episode loop: env ``i`` plays one episode from ``reset(seed=seeds[i])``, all
    stepped together until each has ended.

    ``act(indices, observations)`` returns the actions (a sequence or an array, in the order of
    ``indices``) of the envs still playing, given their latest observations: one call per step
    for all of them, so a batched policy encodes and acts on them in one batch.
    ``watch(i, env)``, if given, is called after env ``i``'s reset and after each of its steps
    (to render a frame, say); ``ended(i, episode)``, if given, as soon as env ``i``'s episode
    has ended, with its :class:`Episode` (to caption its frames with the outcome, say).
    An episode's outcome is the ``event`` of the info of the step that terminated it (its
    name, or the name of its code from an env made with ``numeric_info=True``), else
    ``"timeout"``.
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
                outcomes[i] = event_name(info["event"])
            if not (terminated or truncated):
                observations[i] = obs
                still.append(i)
            elif ended is not None:
                ended(i, Episode(int(seeds[i]), rewards[i], outcomes[i], targets[i]))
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

    @property
    def timeout_rate(self) -> float:
        return self.outcomes.count("timeout") / max(len(self.outcomes), 1)

    def rate_interval(
        self, outcome: str, *, confidence: float = DEFAULT_CONFIDENCE
    ) -> tuple[float, float]:
        """The Wilson score interval of the rate of ``outcome`` (one of :data:`OUTCOMES`)."""
        if outcome not in OUTCOMES:
            raise ValueError(f"unknown outcome {outcome!r}; choose one of {OUTCOMES}")
        count = self.outcomes.count(outcome)
        return wilson_interval(count, len(self.outcomes), confidence=confidence)

    @property
    def mean_targets(self) -> float:
        """Targets proposed per episode (env steps), on average; NaN without episodes."""
        return float(np.mean(self.targets)) if self.targets else math.nan

    def targets_interval(self, *, confidence: float = DEFAULT_CONFIDENCE) -> tuple[float, float]:
        """The percentile bootstrap interval of :attr:`mean_targets`, its resamples drawn from
        the named stream :data:`~lidar_nav_envs.seeds.EVALUATION_BOOTSTRAP` of :attr:`seed`
        (the same episodes always give the same interval)."""
        rng = seeds.stream(self.seed, seeds.EVALUATION_BOOTSTRAP)
        return bootstrap_mean_interval(self.targets, rng, confidence=confidence)

    def summary(self, *, confidence: float = DEFAULT_CONFIDENCE) -> dict[str, Any]:
        """The evaluation as JSON-ready figures: rates in [0, 1] with their Wilson intervals,
        mean targets per episode with its bootstrap interval, and the outcome per episode."""
        figures: dict[str, Any] = {
            "agent": self.agent,
            "episodes": self.episodes,
            "seed": self.seed,
            "max_targets": self.max_targets,
            "mean_reward": self.mean_reward,
        }
        for rate, outcome in RATES.items():
            figures[f"{rate}_rate"] = self.outcomes.count(outcome) / max(len(self.outcomes), 1)
            figures[f"{rate}_interval"] = list(self.rate_interval(outcome, confidence=confidence))
        figures["mean_targets"] = self.mean_targets
        figures["targets_interval"] = list(self.targets_interval(confidence=confidence))
        figures["outcomes"] = list(self.outcomes)
        figures["targets"] = list(self.targets)
        return figures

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
    watch: Watch | None = None,
    ended: Ended | None = None,
    progress: bool = False,
) -> Evaluation:
    """Play ``episodes`` episodes, episode ``i`` reset with ``seed + i``; agent ``reset`` too.

    ``agent(observation, env)`` returns an action; an SB3 model works through
    :func:`policy_agent`. The same ``seed`` gives every agent the same rooms and start poses.
    ``watch(i, env)`` and ``ended(i, episode)`` as for :func:`play_episodes`, with ``i`` the
    episode's index. ``progress``: a progress bar over the episodes (where tqdm is installed).
    """
    played = []
    label = name or getattr(agent, "name", type(agent).__name__)
    for episode in track(range(episodes), enabled=progress, description=label, unit="episode"):
        if hasattr(agent, "reset"):
            agent.reset(seed + episode)
        played += play_episodes(
            lambda _indices, observations: [agent(observations[0], env)],
            [env],
            [seed + episode],
            watch=_shifted(watch, episode),
            ended=_shifted(ended, episode),
        )
    return Evaluation.of(played, agent=label, max_targets=_max_targets(env))


def evaluate_references(
    env: gym.Env, *, episodes: int, seed: int, progress: bool = False
) -> dict[str, Evaluation]:
    """Every reference agent (:data:`REFERENCE_AGENTS`) on ``env``'s episodes ``seed + i``.

    ``env`` must observe the raw scan (the pole-blind walker reads it); the rooms and start
    poses are those any other agent gets from the same seeds, whatever it observes."""
    return {
        name: evaluate(
            make_reference_agent(name, env),
            env,
            episodes=episodes,
            seed=seed,
            name=name,
            progress=progress,
        )
        for name in REFERENCE_AGENTS
    }


def _shifted(callback: Callable[..., None] | None, offset: int) -> Callable[..., None] | None:
    """``callback(i, ...)`` of episode indices, called with ``offset + i`` (``None`` stays)."""
    if callback is None:
        return None
    return lambda i, *rest: callback(offset + i, *rest)


def _max_targets(env: gym.Env) -> int:
    return int(getattr(getattr(env.unwrapped, "task", None), "max_targets", 0))


def evaluate_batched(
    act: Callable[[list[Any]], Any],
    envs: Sequence[gym.Env],
    *,
    episodes: int,
    seed: int,
    name: str,
    watch: Watch | None = None,
    ended: Ended | None = None,
    progress: bool = False,
) -> Evaluation:
    """A batched policy on ``episodes`` episodes, episode ``i`` reset with ``seed + i``: the
    same episodes as :func:`evaluate`'s, played ``len(envs)`` at a time by
    :func:`play_episodes`.

    ``act(observations)`` returns one action per observation (a trained agent's ``act`` on a
    batch): one call per step for all the envs still playing. ``watch`` and ``ended`` as for
    :func:`evaluate` (``i``: the episode's index). ``progress``: a bar over the rounds.
    """
    if not envs:
        raise ValueError("evaluate_batched needs at least one env")
    played: list[Episode] = []
    starts = range(0, episodes, len(envs))
    for start in track(starts, enabled=progress, description=name, unit="round"):
        count = min(len(envs), episodes - start)
        played += play_episodes(
            lambda _indices, observations: act(observations),
            envs[:count],
            [seed + start + i for i in range(count)],
            watch=_shifted(watch, start),
            ended=_shifted(ended, start),
        )
    return Evaluation.of(played, agent=name, max_targets=_max_targets(envs[0]))


INTERVAL_METHODS = {
    "rates": "Wilson score interval",
    "mean_targets": f"percentile bootstrap of the mean ({BOOTSTRAP_RESAMPLES:,} resamples)",
}
"""How :meth:`Evaluation.summary`'s intervals are made (the evaluate command records this)."""


def _interval(value: float, interval: Sequence[float], digits: int) -> str:
    low, high = interval
    return f"{value:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def evaluation_table(
    evaluations: Sequence[Evaluation], *, confidence: float = DEFAULT_CONFIDENCE
) -> str:
    """A Markdown table of ``evaluations`` (one row each): the success, collision and timeout
    rates and the mean targets per episode, each with its ``confidence`` interval, and a line
    below saying how the intervals are made."""
    lines = [
        "| agent | episodes | success | collision | timeout | targets per episode |",
        "|---|---:|---|---|---|---|",
    ]
    for evaluation in evaluations:
        figures = evaluation.summary(confidence=confidence)
        cells = [
            _interval(figures[f"{rate}_rate"], figures[f"{rate}_interval"], 2) for rate in RATES
        ]
        targets = _interval(figures["mean_targets"], figures["targets_interval"], 1)
        lines.append(
            f"| {evaluation.agent} | {evaluation.episodes} | {' | '.join(cells)} | {targets} |"
        )
    limit = max((e.max_targets for e in evaluations), default=0)
    lines.append(
        f"\n{confidence:.0%} intervals: {INTERVAL_METHODS['rates']} for the rates, "
        f"{INTERVAL_METHODS['mean_targets']} for the targets; episodes of at most {limit} "
        "targets, episode i reset with seed + i for every agent."
    )
    return "\n".join(lines)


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
