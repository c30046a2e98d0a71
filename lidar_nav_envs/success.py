"""The words of an agent's success, in one place: *solved*, *late success*, *success area*.

An evaluation (after every epoch of a training run) plays seeded episodes and records their
success rate; a run's curve is its evaluations in order (:func:`success_area`: the area under
it). The experiment's report
(:mod:`lidar_nav_envs.experiment.reporting`), the encoder board and the benchmark's RL column
(:mod:`lidar_nav_envs.encoder_eval.rl_results`) both score a run with :func:`late_success`, so
the package names one figure for an agent (``docs/design.md``'s vocabulary).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

SOLVED_SUCCESS = 0.9
"""An epoch counts as *solved* when the evaluation success rate reaches this."""

LATE_EPOCHS = 5
"""*Late success*: a seed's mean success over its last this many evaluations (less noisy than
the last evaluation alone, whose standard error is about 0.1 on 20 episodes)."""


def late_success(success: Sequence[float]) -> float:
    """A run's late success: the mean of its last :data:`LATE_EPOCHS` evaluation success rates
    (all of them where it has fewer), ``success`` in epoch order; NaN without any."""
    values = [float(value) for value in success]
    return float(np.mean(values[-LATE_EPOCHS:])) if values else float("nan")


def success_area(success: Sequence[float]) -> float:
    """The area under a run's success curve over its budget, scaled to ``[0, 1]``: the mean of
    all its evaluation success rates (evaluations every epoch, equally spaced); NaN without
    any. It credits learning early, where late success credits where a run ends."""
    values = [float(value) for value in success]
    return float(np.mean(values)) if values else float("nan")


__all__ = ["LATE_EPOCHS", "SOLVED_SUCCESS", "late_success", "success_area"]
