"""The engine's frozen configurations: TD3's hyper-parameters and the run's schedule."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from lidar_nav_envs._validation import check_integer, check_number


@dataclass(frozen=True)
class TD3Config:
    """TD3 as in the paper, with stable-baselines3's defaults where the paper is silent, except
    for the vector envs, batch and update-to-data ratio (the engine's wall-clock settings, also
    :class:`~lidar_nav_envs.rl.AgentConfig`'s: 8 envs, batch 128, ratio 0.5).

    Actions live in TD3's scaled space ``[-1, 1]^2`` (tanh output); the env gets them times the
    action box's half-width (2 m for the lidar-nav envs). Noise figures are in scaled units, as
    stable-baselines3 adds them (``action_noise=0.6`` is 1.2 m of std in a +-2 m box).

    Attributes:
        net_arch: hidden layers (ReLU) of the actor and of each of the twin critics.
        learning_rate: Adam's, actor and critics.
        batch_size: transitions per gradient update (per seed).
        buffer_size: replay capacity per seed, transitions.
        learning_starts: env steps per seed taken with uniform random actions before the first
            update (as stable-baselines3, exploration noise is added to them too).
        gamma: discount; tau: Polyak factor of the target networks.
        policy_delay: critic updates per actor (and target) update.
        target_policy_noise, target_noise_clip: target policy smoothing (scaled units).
        action_noise: std of the Gaussian exploration noise (scaled units), drawn per env.
        num_envs: envs per seed, stepped together (one policy call for all envs and seeds).
        train_every: vector steps between two training calls.
        gradient_steps: gradient updates per seed in each training call. The update-to-data
            ratio is ``gradient_steps / (train_every * num_envs)`` (:attr:`utd_ratio`);
            ``lidar-nav train --engine sb3`` with ``--num-envs 4 --batch-size 256`` (its settings
            before this engine) has ratio 1.
    """

    net_arch: tuple[int, ...] = (128, 128)
    learning_rate: float = 1e-3
    batch_size: int = 128
    buffer_size: int = 200_000
    learning_starts: int = 1_000
    gamma: float = 0.99
    tau: float = 0.005
    policy_delay: int = 2
    target_policy_noise: float = 0.2
    target_noise_clip: float = 0.5
    action_noise: float = 0.6
    num_envs: int = 8
    train_every: int = 1
    gradient_steps: int = 4

    def __post_init__(self) -> None:
        name = type(self).__name__
        object.__setattr__(self, "net_arch", tuple(int(u) for u in self.net_arch))
        if not self.net_arch:
            raise ValueError(f"{name}.net_arch needs at least one hidden layer")
        for units in self.net_arch:
            check_integer(name, "net_arch", units, low=1, high=1 << 16)
        for field_name, low in (
            ("batch_size", 1),
            ("buffer_size", 1),
            ("learning_starts", 0),
            ("policy_delay", 1),
            ("num_envs", 1),
            ("train_every", 1),
            ("gradient_steps", 0),
        ):
            check_integer(name, field_name, getattr(self, field_name), low=low, high=10**12)
        check_number(
            name, "learning_rate", self.learning_rate, low=0.0, high=1.0, low_inclusive=False
        )
        check_number(name, "gamma", self.gamma, low=0.0, high=1.0)
        check_number(name, "tau", self.tau, low=0.0, high=1.0)
        for field_name in ("target_policy_noise", "target_noise_clip", "action_noise"):
            check_number(name, field_name, getattr(self, field_name), low=0.0, high=100.0)

    @property
    def utd_ratio(self) -> float:
        """Gradient updates per env step of one seed."""
        return self.gradient_steps / (self.train_every * self.num_envs)


FAST_TD3 = TD3Config()
"""The engine's wall-clock settings (the defaults): 8 envs per seed, batch 128, update-to-data
ratio 0.5 (the paper fixes neither), also :class:`~lidar_nav_envs.rl.AgentConfig`'s (so of
``lidar-nav train``); measured against stable-baselines3's settings in ``speed/rl_engine.py``."""

SB3_SETTINGS = TD3Config(num_envs=4, batch_size=256, gradient_steps=4)
"""``lidar-nav train``'s settings before this engine (4 envs, batch 256, ratio 1)."""


@dataclass(frozen=True)
class Schedule:
    """How long to train and how to evaluate, as ``lidar-nav train`` does.

    Attributes:
        total_steps: env steps per seed (summed over its envs).
        epoch_steps: env steps per seed between evaluations (and checkpoints).
        eval_episodes: episodes of each evaluation; episode ``i`` is reset with
            ``eval_seed + i`` and played by the deterministic policy.
    """

    total_steps: int = 30_000
    epoch_steps: int = 2_000
    eval_episodes: int = 20
    eval_seed: int = 10_000

    def __post_init__(self) -> None:
        name = type(self).__name__
        for field_name, low in (
            ("total_steps", 1),
            ("epoch_steps", 1),
            ("eval_episodes", 1),
            ("eval_seed", 0),
        ):
            check_integer(name, field_name, getattr(self, field_name), low=low, high=10**12)

    def epoch_ends(self, before: int, after: int) -> bool:
        """Whether the env steps from ``before`` to ``after`` (per seed) pass an epoch end, a
        multiple of ``epoch_steps``: where a run evaluates, whether or not it was resumed."""
        return after // self.epoch_steps > before // self.epoch_steps

    def resumed_evaluations(
        self, rows: Sequence[dict[str, Any]], steps: int
    ) -> list[dict[str, Any]]:
        """The rows of ``evaluations.csv`` that a run resumed at ``steps`` env steps keeps.

        Rows past ``steps`` go (written after the state the run resumes from). Where training
        goes on (``steps < total_steps``), the earlier budget's final evaluation goes too when
        it fell between two epoch ends (300 steps with epochs of 200): the resumed run then
        evaluates at every epoch end and at its last step, as an uninterrupted run to the new
        budget does (200, 400, 600, 800, 900 for 900 steps), and row ``k`` is epoch ``k`` for
        every seed (the experiment aligns seeds' curves by epoch). That final evaluation
        measured an agent the resumed run trains on from; its steps were never an epoch end.
        """

        def at(row: dict[str, Any]) -> int:
            return int(float(row["steps"]))

        kept = [dict(row) for row in rows if at(row) <= steps]
        if kept and steps < self.total_steps:
            before = at(kept[-2]) if len(kept) > 1 else 0
            if not self.epoch_ends(before, at(kept[-1])):
                kept.pop()
        return kept
