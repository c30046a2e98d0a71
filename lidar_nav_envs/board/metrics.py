"""The board's metrics: the figures of an encoder's row of ``bench-encoders``' ``results.json``
that the board sets against the agent, each by one flat name.

:func:`metrics_of` reads them from a row (a plain ``dict``, as ``results.json`` holds it), so
this module knows the benchmark's layout without importing the benchmark.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class BoardMetric:
    """One metric of the board.

    Attributes:
        name: its flat name (a key of a board row's ``metrics``).
        path: where it stands in a ``results.json`` encoder row (keys, outermost first).
        definition: what it measures, in a line (units where it has them).
        cost: which part of the benchmark computes it (``"reconstruction"``,
            ``"pole probes"``, ``"agent probes"``), for the cost column of the board's page.
    """

    name: str
    path: tuple[str, ...]
    definition: str
    cost: str


BOARD_METRICS: tuple[BoardMetric, ...] = (
    BoardMetric(
        "active_dims",
        ("latent_activity", "active"),
        "latent dimensions whose posterior mean varies across the test scans (variance above "
        "0.01); 0: a collapsed latent, a near-constant input for the agent (the probes "
        "standardise their inputs and do not see it)",
        "pole probes",
    ),
    BoardMetric(
        "reconstruction_mse",
        ("mse", "mean"),
        "squared error of the decoded occupancy image, summed over its 320 x 320 pixels "
        "(test scans; the pipeline's own metric; encoders without a decoder have none)",
        "reconstruction",
    ),
    BoardMetric(
        "false_positives",
        ("fp", "mean"),
        "pixels drawn occupied that are free, per test scan",
        "reconstruction",
    ),
    BoardMetric(
        "false_negatives",
        ("fn", "mean"),
        "occupied pixels drawn free, per test scan",
        "reconstruction",
    ),
    BoardMetric(
        "pole_probability",
        ("pole_reconstruction", "pole_probability"),
        "mean expected occupancy the decoder draws at the pole's pixels (test scans)",
        "reconstruction",
    ),
    BoardMetric(
        "pole_gain_ridge",
        ("pole_information", "ridge", "gain"),
        "R^2 of the pole position from latent and pole-blind room minus from the room alone "
        "(ridge probe)",
        "pole probes",
    ),
    BoardMetric(
        "pole_gain_knn",
        ("pole_information", "knn", "gain"),
        "R^2 of the pole position from latent and pole-blind room minus from the room alone "
        "(k-nearest-neighbour probe)",
        "pole probes",
    ),
    BoardMetric(
        "pole_gain_mlp",
        ("pole_information", "mlp", "gain"),
        "R^2 of the pole position from latent and pole-blind room minus from the room alone "
        "(an MLP probe of the agent's size)",
        "pole probes",
    ),
    BoardMetric(
        "target_probe_r2",
        ("probe_target", "r2"),
        "R^2 of the pole position (robot frame) from the latent alone (ridge)",
        "pole probes",
    ),
    BoardMetric(
        "obstacle_probe_r2",
        ("probe_obstacle", "r2"),
        "R^2 of the distance to the nearest obstacle from the latent alone (ridge)",
        "pole probes",
    ),
    BoardMetric(
        "expert_action_r2_ridge",
        ("expert_action_r2_ridge",),
        "R^2 of the scripted oracle's next target from the latent, held-out episodes (ridge)",
        "agent probes",
    ),
    BoardMetric(
        "expert_action_r2_mlp",
        ("expert_action_r2_mlp",),
        "R^2 of the scripted oracle's next target from the latent, held-out episodes (small MLP)",
        "agent probes",
    ),
    BoardMetric(
        "reward_auc_linear",
        ("reward_auc_linear",),
        "AUC of whether a candidate target reaches the pole, from the latent and the target "
        "(logistic regression), held-out episodes",
        "agent probes",
    ),
    BoardMetric(
        "reward_auc_mlp",
        ("reward_auc_mlp",),
        "AUC of whether a candidate target reaches the pole, from the latent and the target "
        "(small MLP), held-out episodes",
        "agent probes",
    ),
    BoardMetric(
        "collision_auc_linear",
        ("collision_auc_linear",),
        "AUC of whether the path to a candidate target hits a wall or another obstacle first, "
        "from the latent and the target (logistic regression), held-out episodes",
        "agent probes",
    ),
    BoardMetric(
        "collision_auc_mlp",
        ("collision_auc_mlp",),
        "AUC of whether the path to a candidate target hits a wall or another obstacle first, "
        "from the latent and the target (small MLP), held-out episodes",
        "agent probes",
    ),
    BoardMetric(
        "expert_action_gain_goal_observed",
        ("expert_action_gain_goal_observed",),
        "R^2 of the scripted oracle's next target from the latent and the goal minus from the "
        "goal alone (small MLP), held-out episodes: what the latent adds to an observed goal",
        "agent probes",
    ),
)
"""Every metric the board correlates with the agent's late success, in the page's order."""

METRIC_NAMES: tuple[str, ...] = tuple(metric.name for metric in BOARD_METRICS)


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def metrics_of(row: Mapping[str, Any]) -> dict[str, float | None]:
    """Every metric of :data:`BOARD_METRICS` of one encoder row of ``results.json`` (``None``
    where the benchmark has no value: no decoder, no pole, the probes switched off)."""
    found: dict[str, float | None] = {}
    for metric in BOARD_METRICS:
        value: Any = row
        for key in metric.path:
            value = value.get(key) if isinstance(value, Mapping) else None
        found[metric.name] = _number(value)
    return found


__all__ = ["BOARD_METRICS", "METRIC_NAMES", "BoardMetric", "metrics_of"]
