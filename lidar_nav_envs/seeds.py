"""Named seed streams: every place that derives a random generator from a user's seed.

A user gives one integer ``seed``; each consumer draws from its own stream
``numpy.random.default_rng([seed, STREAM, ...])`` so that the streams are independent and adding
a consumer changes nobody else's numbers. The values are part of the project's results: bundled
datasets, splits, benchmark subsets and figures were made with them, so changing one changes
those results. Add a new stream instead of reusing one.

:func:`uniform` is ``Generator.uniform`` without its argument handling (and :func:`scaled` its
arithmetic), for the hot loops of room generation and start-pose sampling.
"""

from __future__ import annotations

from typing import Any

import numpy as np

COLLECTION_ROOMS = 0xC011EC7
"""``[seed, COLLECTION_ROOMS, room]``: one room of a dataset collection (room seed, start poses,
the random walk)."""

SPLIT_ROOMS = 0xD5
"""``[seed, SPLIT_ROOMS]``: which rooms of a collection go to train, validation and test."""

VALIDATION_SUBSET = 7
"""``[seed, VALIDATION_SUBSET]``: the validation scans a VAE training run scores each epoch."""

BASE_RATE_SAMPLE = 0xBA5E
"""``[seed, BASE_RATE_SAMPLE]``: the training scans whose images give a VAE run's output base
rate (``TrainingConfig.base_rate_bias``)."""

BENCHMARK_SAMPLES = 0xBE7C
"""``[seed, BENCHMARK_SAMPLES]``: the generative model's samples in the reconstruction metrics."""

BENCHMARK_SUBSET = 0x5CA9
"""``[seed, BENCHMARK_SUBSET, split]``: the scans kept when a benchmark caps a split's size."""

BENCHMARK_FIGURES = 0xF16
"""``[seed, BENCHMARK_FIGURES]``: the test scans shown in the benchmark's figures."""

LATENT_SAMPLES = 0x1A7E
"""``[seed, LATENT_SAMPLES]``: latent samples (``output="sample"``) of a batched latent wrapper,
seeded by its ``reset(seed=...)``."""

BENCHMARK_POLE_CONTROLS = 0x9013
"""``[seed, BENCHMARK_POLE_CONTROLS]``: which other scan's pole position each test scan's
"sample near the pole" is compared with (the chance level of the pole metrics)."""

BENCHMARK_POLE_PROBES = 0x9014
"""``[seed, BENCHMARK_POLE_PROBES]``: the k-NN probe's training subset and the MLP probe's
initialisation and batches."""

AGENT_PROBE_EPISODES = 0xA9E0
"""``[seed, AGENT_PROBE_EPISODES]``: the first reset seed of the agent probe set's episodes
(:mod:`lidar_nav_envs.encoder_eval.probe_set`; episode ``i`` and its oracle reset with it
``+ i``)."""

AGENT_PROBE_CANDIDATES = 0xA9E1
"""``[seed, AGENT_PROBE_CANDIDATES]``: the reward probe's candidate targets of every state of
the agent probe set, drawn state after state."""

AGENT_PROBE_SPLIT = 0xA9E2
"""``[seed, AGENT_PROBE_SPLIT]``: which of the agent probe set's episodes are held out, and the
cross-validation folds of the others."""

AGENT_PROBE_FITS = 0xA9E3
"""``[seed, AGENT_PROBE_FITS, probe]``: the agent probes' MLP initialisation and batch order
(``probe``: 0 the expert-action probe, 1 the reward probe, 2 the collision probe)."""

TD3_NETWORKS = 0x7D3
"""``[seed, TD3_NETWORKS]``: a TD3 engine agent's initial actor and critic weights."""

TD3_EXPLORATION = 0x7D3E
"""``[seed, TD3_EXPLORATION]``: its warm-up actions and Gaussian exploration noise."""

TD3_REPLAY = 0x7D3B
"""``[seed, TD3_REPLAY]``: its minibatch indices and target policy smoothing noise."""

TD3_ENVS = 0x7D3F
"""``[seed, TD3_ENVS, env, epoch]``: the reset seed of its training env ``env`` when training
starts or resumes after ``epoch`` evaluations."""

VECTOR_SENSOR_NOISE = 0x5E45
"""``[seed, VECTOR_SENSOR_NOISE]``: the lidar noise of all sub-envs of a native vector env
(:class:`lidar_nav_envs.envs.LidarNavVectorEnv`), seeded by its ``reset(seed=...)``."""

EVALUATION_BOOTSTRAP = 0xB007
"""``[seed, EVALUATION_BOOTSTRAP]``: the resamples of an evaluation's bootstrap interval of the
mean targets per episode (``seed``: the evaluation's first episode seed)."""

VIDEO_SAMPLES = 0x71DE0
"""``[seed, VIDEO_SAMPLES]``: the generative model's samples drawn when a video decodes an
encoder's latent (the video shows the decoder's expectation, never these samples)."""


def stream(seed: int, name: int, *parts: int) -> np.random.Generator:
    """The generator of stream ``name`` (one of this module's constants) for ``seed``."""
    return np.random.default_rng([int(seed), int(name), *(int(p) for p in parts)])


def uniform(rng: np.random.Generator, low: Any, high: Any, size: Any = None) -> Any:
    """``rng.uniform(low, high, size)``: the same draws and the same doubles (numpy computes
    ``low + (high - low) * next_double`` for each number, in C order), without ``uniform``'s
    argument handling, which costs more than the draws where they are few. ``low`` and
    ``high``: floats, or float64 arrays broadcast against ``size``; ``size=None``: one float."""
    return scaled(rng.random() if size is None else rng.random(size), low, high)


def scaled(unit: Any, low: Any, high: Any) -> Any:
    """Uniform numbers in ``[low, high)`` from ``rng.random()``'s numbers ``unit`` in
    ``[0, 1)``: ``low + (high - low) * unit``, numpy's own formula (:func:`uniform`)."""
    return low + (high - low) * unit


__all__ = [
    "AGENT_PROBE_CANDIDATES",
    "AGENT_PROBE_EPISODES",
    "AGENT_PROBE_FITS",
    "AGENT_PROBE_SPLIT",
    "BASE_RATE_SAMPLE",
    "BENCHMARK_FIGURES",
    "BENCHMARK_POLE_CONTROLS",
    "BENCHMARK_POLE_PROBES",
    "BENCHMARK_SAMPLES",
    "BENCHMARK_SUBSET",
    "COLLECTION_ROOMS",
    "EVALUATION_BOOTSTRAP",
    "LATENT_SAMPLES",
    "SPLIT_ROOMS",
    "TD3_ENVS",
    "TD3_EXPLORATION",
    "TD3_NETWORKS",
    "TD3_REPLAY",
    "VALIDATION_SUBSET",
    "VECTOR_SENSOR_NOISE",
    "VIDEO_SAMPLES",
    "scaled",
    "stream",
    "uniform",
]

BOARD_BOOTSTRAP = 0xB0A2D
"""``[seed, BOARD_BOOTSTRAP]``: the encoder board's bootstrap resamples of its encoders
(:mod:`lidar_nav_envs.board`)."""
