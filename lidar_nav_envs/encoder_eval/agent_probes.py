"""The agent probes: does the latent tell what the expert does, which targets pay, and which
are safe?

Light-weight probes of frozen features in the manner of Zhang et al. 2022 ("Light-weight probing
of unsupervised representations for reinforcement learning"), on the fixed seeded probe set of
:mod:`~lidar_nav_envs.encoder_eval.probe_set` (the scripted oracle's states). All read the
encoder's latent (posterior mean) of each state's scan and are scored on held-out *episodes*: a
seeded half of the episodes (:data:`~lidar_nav_envs.seeds.AGENT_PROBE_SPLIT`) is held out, the
other half fits, its penalties chosen by :data:`CV_FOLDS`-fold cross-validation grouped by
episode, the MLPs early-stopped on one of those folds.

Expert-action probe (:func:`expert_action_probe`)
    The oracle's action (the relative target it proposes, 2-d, robot frame, metres) from the
    latent: ridge regression (closed form) and a small MLP
    (:func:`~lidar_nav_envs.encoder_eval.probe_models.fit_mlp`); R^2 on the held-out states,
    variance-weighted over both coordinates. 1: the latent tells the expert's move; 0: no
    better than the mean move.

Reward probe (:func:`reward_probe`)
    From the latent and a candidate target (the probe set's candidates: half uniform in the
    action box, half near the pole), whether the straight path to it reaches the pole (the env's
    own outcome, the reward of that step): a logistic regression on the standardised
    interaction features ``[z, a, z * a_x, z * a_y, z^2, a_x^2, a_y^2, a_x a_y]``
    (:func:`interaction_features`; penalty by cross-validation) and a small MLP on ``[z, a]``;
    the AUC on the held-out candidates. 0.5: chance; the candidates alone (no latent) score
    above it (those near the pole cluster where poles stand), which the reference rows show.

Goal-observed expert probe (:func:`goal_observed_expert_probe`)
    The oracle's action from the latent *and the goal* (the pole's centre, robot frame, metres:
    what an agent on ClutteredRoom-v0 with the goal observed is given beside the latent), by
    the small MLP, against the same MLP on the goal alone: the gain in R^2 is what the latent
    adds to the goal about the expert's move, the detours its obstacles ask for. In SimpleRoom
    the straight move to the pole is nearly always free and the goal alone tells the move: the
    gain is near 0 there.

Collision probe (:func:`collision_probe`)
    The same two models and candidates, for whether the straight path hits a wall or another
    pole first (the env's own outcome, the ``-1`` of that step): does the latent tell which
    targets are safe? In an obstacle-avoidance task (ClutteredRoom-v0 with the goal observed)
    this is what the scan must give the agent; in SimpleRoom only the walls stop a path.

Cost: CPU-seconds (``time.process_time``) per probe, and the encoding separately
(:func:`score_agent_probes`). Measured on one core (SimpleRoom-v0, 1,000 episodes: 1,794
states, 28,704 candidates; building the probe set once, about 2 s): a range VAE about 0.3 s to
encode and 3 s for the expert-action and reward probes, the pole-position reference row about
6 s (its MLPs train longest); ``results/encoders/simple-agent-probes/`` and
``docs/benchmarking.md``. The collision probe costs about as much as the reward probe.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lidar_nav_envs import seeds
from lidar_nav_envs.encoder_eval.errors import EncoderError
from lidar_nav_envs.encoder_eval.latents import DEFAULT_BATCH_SIZE, encode_ranges
from lidar_nav_envs.encoder_eval.pole import POLE_RADIUS_BY_ENV, pole_beams, pole_blind_features
from lidar_nav_envs.encoder_eval.probe_models import (
    auc,
    fit_logistic,
    fit_mlp,
    logistic_cv,
    ridge_cv,
    standardiser,
)
from lidar_nav_envs.encoder_eval.probe_set import ProbeSet
from lidar_nav_envs.encoder_eval.probes import fit_ridge, score_prediction
from lidar_nav_envs.encoders import Encoder

FloatArray = NDArray[np.float64]

HELD_OUT_FRACTION = 0.5
"""The share of the probe set's episodes held out for scoring."""

CV_FOLDS = 5
"""Cross-validation folds (of episodes) of the fit half; the first one early-stops the MLPs."""

EXPERT_PROBE, REWARD_PROBE, COLLISION_PROBE, GOAL_OBSERVED_EXPERT_PROBE = 0, 1, 2, 3
"""The parts of the named stream :data:`~lidar_nav_envs.seeds.AGENT_PROBE_FITS` per probe."""

HEADLINE_KEYS = (
    "expert_action_r2_ridge",
    "expert_action_r2_mlp",
    "reward_auc_linear",
    "reward_auc_mlp",
    "collision_auc_linear",
    "collision_auc_mlp",
    "expert_action_gain_goal_observed",
)
"""The agent probes' figures in each encoder's row of ``results.json`` (beside
``probe_cpu_seconds``)."""


def episode_folds(episodes: NDArray[np.int64], seed: int) -> NDArray[np.int64]:
    """Per state, ``-1`` when its episode is held out, else its episode's fold
    ``0 .. CV_FOLDS - 1``: a seeded permutation of the episodes
    (:data:`~lidar_nav_envs.seeds.AGENT_PROBE_SPLIT`), the first :data:`HELD_OUT_FRACTION` held
    out, the others dealt round the folds."""
    episodes = np.asarray(episodes, dtype=np.int64)
    count = int(episodes.max()) + 1
    order = seeds.stream(seed, seeds.AGENT_PROBE_SPLIT).permutation(count)
    held = round(count * HELD_OUT_FRACTION)
    fold = np.empty(count, dtype=np.int64)
    fold[order[:held]] = -1
    fold[order[held:]] = np.arange(count - held) % CV_FOLDS
    return fold[episodes]


def _check(latents: np.ndarray, probe_set: ProbeSet) -> FloatArray:
    z = np.asarray(latents, dtype=np.float64)
    if z.ndim != 2 or len(z) != probe_set.states or not np.all(np.isfinite(z)):
        raise ValueError(
            f"latents must be finite, one row per probe state ({probe_set.states}), got "
            f"shape {z.shape}"
        )
    return z


@dataclass(frozen=True)
class ExpertActionResult:
    """The expert-action probe on held-out episodes (see the module docstring).

    Attributes:
        r2_ridge, r2_mlp: R^2 of the oracle's action, both coordinates together.
        ridge_lambda: chosen by cross-validation; mlp_epochs: the MLP's kept epoch.
        fit_states, test_states: states fitted on / scored on; cpu_seconds: the probe's cost.
    """

    r2_ridge: float
    r2_mlp: float
    ridge_lambda: float
    mlp_epochs: int
    fit_states: int
    test_states: int
    cpu_seconds: float


def expert_action_probe(
    latents: np.ndarray, probe_set: ProbeSet, *, seed: int
) -> ExpertActionResult:
    """Ridge and a small MLP from ``latents`` (one row per probe state) to the oracle's action,
    fitted on the fit episodes, R^2 on the held-out ones (``seed``: the split and the MLP)."""
    started = time.process_time()
    z = _check(latents, probe_set)
    y = probe_set.actions.astype(np.float64)
    folds = episode_folds(probe_set.episode, seed)
    fit, test = folds >= 0, folds < 0
    penalty = ridge_cv(z[fit], y[fit], folds[fit])
    r2_ridge, _ = score_prediction(y[test], fit_ridge(z[fit], y[fit], penalty).predict(z[test]))
    r2_mlp, epochs = _expert_mlp_r2(z, probe_set, folds, seed=seed, part=EXPERT_PROBE)
    return ExpertActionResult(
        r2_ridge=r2_ridge,
        r2_mlp=r2_mlp,
        ridge_lambda=penalty,
        mlp_epochs=epochs,
        fit_states=int(fit.sum()),
        test_states=int(test.sum()),
        cpu_seconds=time.process_time() - started,
    )


def _expert_mlp_r2(
    features: FloatArray, probe_set: ProbeSet, folds: NDArray[np.int64], *, seed: int, part: int
) -> tuple[float, int]:
    """The small MLP from ``features`` (one row per probe state) to the oracle's action, trained
    on the fit episodes but fold 0, early-stopped on fold 0: its R^2 on the held-out episodes,
    and its kept epoch (``part``: its part of the named stream
    :data:`~lidar_nav_envs.seeds.AGENT_PROBE_FITS`)."""
    y = probe_set.actions.astype(np.float64)
    train, stop, test = (folds >= 0) & (folds != 0), folds == 0, folds < 0
    mlp = fit_mlp(
        features[train], y[train], (features[stop], y[stop]), loss="squared",
        rng=seeds.stream(seed, seeds.AGENT_PROBE_FITS, part),
    )  # fmt: skip
    r2, _ = score_prediction(y[test], mlp.predict(features[test]))
    return r2, mlp.epochs


@dataclass(frozen=True)
class GoalObservedExpertResult:
    """The goal-observed expert probe on held-out episodes (see the module docstring).

    Attributes:
        r2_mlp: R^2 of the oracle's action from the latent and the goal (small MLP).
        r2_goal_alone_mlp: the same MLP's R^2 from the goal alone (the same for every encoder
            of a probe set: what an agent told the goal knows without the scan).
        gain_mlp: ``r2_mlp - r2_goal_alone_mlp``, what the latent adds to the goal.
        mlp_epochs: the kept epoch of the MLP on latent and goal; cpu_seconds: the probe's
            cost (both MLPs).
    """

    r2_mlp: float
    r2_goal_alone_mlp: float
    gain_mlp: float
    mlp_epochs: int
    cpu_seconds: float


def goal_observed_expert_probe(
    latents: np.ndarray, probe_set: ProbeSet, *, seed: int
) -> GoalObservedExpertResult:
    """The small MLP from ``latents`` (one row per probe state) and the goal (the pole's centre,
    robot frame, m) to the oracle's action, and from the goal alone, both fitted on the fit
    episodes (the same MLP initialisation and batch order), R^2 on the held-out ones."""
    started = time.process_time()
    z = _check(latents, probe_set)
    goal = probe_set.target_relative.astype(np.float64)
    folds = episode_folds(probe_set.episode, seed)
    part = GOAL_OBSERVED_EXPERT_PROBE
    r2, epochs = _expert_mlp_r2(np.hstack([z, goal]), probe_set, folds, seed=seed, part=part)
    alone, _ = _expert_mlp_r2(goal, probe_set, folds, seed=seed, part=part)
    return GoalObservedExpertResult(
        r2_mlp=r2,
        r2_goal_alone_mlp=alone,
        gain_mlp=r2 - alone,
        mlp_epochs=epochs,
        cpu_seconds=time.process_time() - started,
    )


def interaction_features(z: FloatArray, a: FloatArray) -> FloatArray:
    """``[z, a, z * a_x, z * a_y, z^2, a_x^2, a_y^2, a_x a_y]`` ``(n, 4k + 5)`` of latents ``z``
    ``(n, k)`` and targets ``a`` ``(n, 2)`` (standardise both first): what a linear model needs
    to weigh a target by what the latent says; for a latent holding the pole ``p`` it can score
    ``-|a - p|^2 = 2 p . a - |a|^2 - |p|^2``, how near the target ends to the pole (without the
    squares of ``z`` it could not compare states by ``|p|``, and the pole itself would score
    below latents that hold more)."""
    return np.hstack([z, a, z * a[:, :1], z * a[:, 1:], z * z, a * a, a[:, :1] * a[:, 1:]])


@dataclass(frozen=True)
class OutcomeResult:
    """A candidate-outcome probe (the reward or the collision probe) on held-out episodes (see
    the module docstring).

    Attributes:
        auc_linear, auc_mlp: AUC of the outcome ("the path to the candidate reaches the pole";
            "it hits an obstacle first").
        logistic_lambda: chosen by cross-validation; mlp_epochs: the MLP's kept epoch.
        fit_candidates, test_candidates: (state, candidate) pairs fitted on / scored on;
        test_outcome_fraction: the share of the scored pairs with the outcome;
        cpu_seconds: the probe's cost.
    """

    auc_linear: float
    auc_mlp: float
    logistic_lambda: float
    mlp_epochs: int
    fit_candidates: int
    test_candidates: int
    test_outcome_fraction: float
    cpu_seconds: float


def reward_probe(latents: np.ndarray, probe_set: ProbeSet, *, seed: int) -> OutcomeResult:
    """Logistic regression on :func:`interaction_features` and a small MLP on ``[z, a]``:
    whether each candidate's path reaches the pole, AUC on the held-out episodes' candidates."""
    return _outcome_probe(latents, probe_set, probe_set.reaches, seed=seed, part=REWARD_PROBE)


def collision_probe(latents: np.ndarray, probe_set: ProbeSet, *, seed: int) -> OutcomeResult:
    """As :func:`reward_probe`, for whether each candidate's path hits a wall or another
    obstacle first."""
    return _outcome_probe(latents, probe_set, probe_set.collides, seed=seed, part=COLLISION_PROBE)


def _outcome_probe(
    latents: np.ndarray, probe_set: ProbeSet, outcome: np.ndarray, *, seed: int, part: int
) -> OutcomeResult:
    """Both models for ``outcome`` ``(S, C)`` of the candidates; ``part``: the MLP's part of
    the named stream :data:`~lidar_nav_envs.seeds.AGENT_PROBE_FITS`."""
    started = time.process_time()
    z = _check(latents, probe_set)
    per_state = probe_set.candidates.shape[1]
    state = np.repeat(np.arange(probe_set.states), per_state)
    a = probe_set.candidates.reshape(-1, 2).astype(np.float64)
    y = outcome.ravel().astype(np.float64)
    state_folds = episode_folds(probe_set.episode, seed)
    folds = state_folds[state]
    fit, test = folds >= 0, folds < 0
    zs = standardiser(z[state_folds >= 0])(z)[state]
    as_ = standardiser(a[fit])(a)
    features = interaction_features(zs, as_)
    penalty = logistic_cv(features[fit], y[fit], folds[fit])
    linear = fit_logistic(features[fit], y[fit], penalty).logits(features[test])
    train, stop = fit & (folds != 0), folds == 0
    inputs = np.hstack([zs, as_])
    mlp = fit_mlp(
        inputs[train], y[train], (inputs[stop], y[stop]), loss="logistic",
        rng=seeds.stream(seed, seeds.AGENT_PROBE_FITS, part),
    )  # fmt: skip
    return OutcomeResult(
        auc_linear=auc(y[test], linear),
        auc_mlp=auc(y[test], mlp.predict(inputs[test])),
        logistic_lambda=penalty,
        mlp_epochs=mlp.epochs,
        fit_candidates=int(fit.sum()),
        test_candidates=int(test.sum()),
        test_outcome_fraction=float(y[test].mean()) if test.any() else math.nan,
        cpu_seconds=time.process_time() - started,
    )


@dataclass(frozen=True)
class AgentProbes:
    """The agent probes of one latent, and what encoding the probe set cost."""

    expert_action: ExpertActionResult
    reward: OutcomeResult
    collision: OutcomeResult
    goal_observed_expert: GoalObservedExpertResult
    encoding_cpu_seconds: float = 0.0

    def headline(self) -> dict[str, float]:
        """The figures of :data:`HEADLINE_KEYS`."""
        return {
            "expert_action_r2_ridge": self.expert_action.r2_ridge,
            "expert_action_r2_mlp": self.expert_action.r2_mlp,
            "reward_auc_linear": self.reward.auc_linear,
            "reward_auc_mlp": self.reward.auc_mlp,
            "collision_auc_linear": self.collision.auc_linear,
            "collision_auc_mlp": self.collision.auc_mlp,
            "expert_action_gain_goal_observed": self.goal_observed_expert.gain_mlp,
        }

    @property
    def cpu_seconds(self) -> float:
        """Encoding and the four probes."""
        probes = (self.expert_action, self.reward, self.collision, self.goal_observed_expert)
        return self.encoding_cpu_seconds + sum(probe.cpu_seconds for probe in probes)

    def entry(self) -> dict[str, Any]:
        """The encoder row's entries: :data:`HEADLINE_KEYS`, ``probe_cpu_seconds`` and
        ``agent_probes`` (the rest: penalties, epochs, sizes, each probe's cost)."""
        detail = {
            "encoding_cpu_seconds": self.encoding_cpu_seconds,
            "expert_action": {
                k: v for k, v in asdict(self.expert_action).items() if not k.startswith("r2_")
            },
            **{
                name: {k: v for k, v in asdict(probe).items() if not k.startswith("auc_")}
                for name, probe in (("reward", self.reward), ("collision", self.collision))
            },
            "goal_observed_expert": {
                k: v for k, v in asdict(self.goal_observed_expert).items() if k != "gain_mlp"
            },
        }
        return {**self.headline(), "probe_cpu_seconds": self.cpu_seconds, "agent_probes": detail}


NO_AGENT_PROBES: dict[str, Any] = {
    **dict.fromkeys(HEADLINE_KEYS),
    "probe_cpu_seconds": None,
    "agent_probes": None,
}
"""An encoder row's entries when the agent probes did not run (``--no-agent-probes``)."""


def probe_latents(latents: np.ndarray, probe_set: ProbeSet, *, seed: int) -> AgentProbes:
    """The four probes of ``latents`` (one row per probe state; no encoding)."""
    return AgentProbes(
        expert_action_probe(latents, probe_set, seed=seed),
        reward_probe(latents, probe_set, seed=seed),
        collision_probe(latents, probe_set, seed=seed),
        goal_observed_expert_probe(latents, probe_set, seed=seed),
    )


def score_agent_probes(
    encoder: Encoder,
    label: str,
    probe_set: ProbeSet,
    *,
    seed: int,
    batch_size: int = DEFAULT_BATCH_SIZE,
) -> AgentProbes:
    """Encode the probe set's scans with ``encoder`` (posterior means, the wrappers' pipeline)
    and run the four probes, timing the encoding and each probe in CPU-seconds.

    Raises:
        EncoderError: the encoder does not take the probe set's scans (naming it).
    """
    started = time.process_time()
    try:
        latents = encode_ranges(encoder, probe_set.scans, probe_set.lidar, batch_size=batch_size)
    except (ValueError, TypeError, RuntimeError) as error:
        raise EncoderError(
            f"encoder {label!r} does not take the probe set's scans "
            f"({probe_set.config.env_id}, {probe_set.lidar.num_beams} beams): {error}"
        ) from error
    encoding = time.process_time() - started
    probes = probe_latents(latents, probe_set, seed=seed)
    return replace(probes, encoding_cpu_seconds=encoding)


def reference_features(probe_set: ProbeSet) -> dict[str, FloatArray]:
    """The references the encoders are read against, as "latents" of the probe states:
    ``"pole-position"``, the pole's true centre (robot frame: what a latent holding the pole
    exactly gives), and where the pole's size is known ``"pole-blind"``, the room seen without
    the pole (:func:`~lidar_nav_envs.encoder_eval.pole.pole_blind_features`)."""
    features = {"pole-position": probe_set.target_relative.astype(np.float64)}
    radius = POLE_RADIUS_BY_ENV.get(probe_set.config.env_id)
    if radius is not None:
        pole = pole_beams(
            probe_set.scans, probe_set.target_relative, probe_set.lidar, radius=radius
        )
        features["pole-blind"] = pole_blind_features(probe_set.scans, pole, probe_set.lidar)
    return features


def probe_set_entry(probe_set: ProbeSet, *, seed: int) -> dict[str, Any]:
    """``results.json``'s ``agent_probes``: the probe set, the split, the seeds, and the
    reference rows (:func:`reference_features` probed alike)."""
    folds = episode_folds(probe_set.episode, seed)
    return {
        "probe_set": probe_set.describe(),
        "held_out_episodes": len(np.unique(probe_set.episode[folds < 0])),
        "fit_episodes": len(np.unique(probe_set.episode[folds >= 0])),
        "cv_folds": CV_FOLDS,
        "seed": seed,
        "seed_streams": {
            name: getattr(seeds, name)
            for name in (
                "AGENT_PROBE_EPISODES",
                "AGENT_PROBE_CANDIDATES",
                "AGENT_PROBE_SPLIT",
                "AGENT_PROBE_FITS",
            )
        },
        "references": {
            name: probe_latents(features, probe_set, seed=seed).entry()
            for name, features in reference_features(probe_set).items()
        },
    }


__all__ = [
    "CV_FOLDS",
    "HEADLINE_KEYS",
    "HELD_OUT_FRACTION",
    "NO_AGENT_PROBES",
    "AgentProbes",
    "ExpertActionResult",
    "GoalObservedExpertResult",
    "OutcomeResult",
    "collision_probe",
    "episode_folds",
    "expert_action_probe",
    "goal_observed_expert_probe",
    "interaction_features",
    "probe_latents",
    "probe_set_entry",
    "reference_features",
    "reward_probe",
    "score_agent_probes",
]
