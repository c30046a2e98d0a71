"""What a TD3 run shows: its :class:`RunResult`, the reference agents' levels
(``references.json``), the learning curve (``learning_curve.png``) and the terminal summary.

Both engines report through these; matplotlib is optional (no curve without it).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lidar_nav_envs import plotting
from lidar_nav_envs.episodes import evaluate_references
from lidar_nav_envs.io import write_json
from lidar_nav_envs.registration import SIMULATED_ENV_IDS
from lidar_nav_envs.rl.config import AgentConfig
from lidar_nav_envs.rl.evaluation import reference_env
from lidar_nav_envs.success import LATE_EPOCHS, late_success


@dataclass(frozen=True)
class RunResult:
    """One seed's finished (or resumed and finished) run: its folder, the steps trained, the
    last and best evaluations, the reference agents' levels and the training speed."""

    run_dir: Path
    steps: int
    final_success_rate: float
    final_mean_reward: float
    best_success_rate: float
    references: dict[str, dict[str, Any]]
    steps_per_second: float
    late_success_rate: float = math.nan
    """The run's late success (:func:`lidar_nav_envs.success.late_success`)."""


def run_result(
    run_dir: Path,
    rows: Sequence[dict[str, Any]],
    *,
    steps: int,
    references: dict[str, dict[str, Any]],
    steps_per_second: float,
) -> RunResult:
    """The :class:`RunResult` of a run whose evaluations are ``rows`` (``evaluations.csv``)."""
    return RunResult(
        run_dir=run_dir,
        steps=steps,
        final_success_rate=float(rows[-1]["success_rate"]),
        final_mean_reward=float(rows[-1]["mean_reward"]),
        best_success_rate=max(float(r["success_rate"]) for r in rows),
        references=references,
        steps_per_second=steps_per_second,
        late_success_rate=late_success([float(r["success_rate"]) for r in rows]),
    )


def reference_levels(config: AgentConfig, run_dir: Path) -> dict[str, dict[str, Any]]:
    """The reference agents' evaluations, computed once per run folder (``references.json``)."""
    path = run_dir / "references.json"
    if path.exists():
        return json.loads(path.read_text())
    references = reference_evaluations(config)
    write_json(path, references)
    return references


def reference_evaluations(config: AgentConfig) -> dict[str, dict[str, Any]]:
    """The reference agents on the run's evaluation episodes (same seeds, same limit), on the
    run's lidar backend (an env that replays recordings has none)."""
    backend = config.backend if config.env_id in SIMULATED_ENV_IDS else None
    env = reference_env(config.env_id, backend)
    try:
        evaluations = evaluate_references(env, episodes=config.eval_episodes, seed=config.eval_seed)
    finally:
        env.close()
    return {
        name: {
            "mean_reward": ev.mean_reward,
            "success_rate": ev.success_rate,
            "collision_rate": ev.collision_rate,
            "max_targets": ev.max_targets,
        }
        for name, ev in evaluations.items()
    }


def plot_learning_curve(
    run_dir: Path, rows: list[dict[str, Any]], references: dict[str, dict[str, Any]], title: str
) -> Path | None:
    """``learning_curve.png``: success rate over steps, with the reference agents' levels.

    Returns ``None`` (and draws nothing) without matplotlib.
    """
    if not plotting.plotting_available():
        return None
    steps = [int(r["steps"]) for r in rows]
    success = [float(r["success_rate"]) for r in rows]
    figure, axis = plotting.new_figure(figsize=(6.4, 4.0), dpi=120)
    axis.plot(steps, success, marker="o", label="TD3 (deterministic policy)")
    styles = {"random": ":", "pole-blind": "--", "scripted-oracle": "-."}
    for name, ref in references.items():
        axis.axhline(
            ref["success_rate"],
            linestyle=styles.get(name, "-"),
            color="gray",
            label=f"{name}: {ref['success_rate']:.2f}",
        )
    axis.set_xlabel("environment steps")
    axis.set_ylabel("success rate (20 seeded episodes)" if rows else "success rate")
    axis.set_ylim(-0.02, 1.02)
    axis.set_title(title)
    axis.legend(loc="best", fontsize=8)
    axis.grid(alpha=0.3)
    figure.tight_layout()
    return plotting.save_figure(run_dir / "learning_curve.png", figure)


def curve_title(config: AgentConfig) -> str:
    """The learning curve's title: env, observation, encoder, goal."""
    return (
        f"{config.env_id}, {config.observation}"
        + (f" ({config.encoder})" if config.observation == "latent" else "")
        + (" + goal" if config.goal_in_observation and config.observation != "oracle" else "")
    )


def update_learning_curve(
    config: AgentConfig,
    run_dir: Path,
    rows: list[dict[str, Any]],
    references: dict[str, dict[str, Any]],
) -> Path | None:
    """Redraw a run's ``learning_curve.png`` after an evaluation (both engines call this)."""
    return plot_learning_curve(run_dir, rows, references, curve_title(config))


def summarize(result: RunResult) -> str:
    """A few lines for the terminal: the agent beside the reference agents."""
    refs = result.references

    def rate(name: str) -> float:
        return float(refs.get(name, {}).get("success_rate", math.nan))

    blind, oracle = rate("pole-blind"), rate("scripted-oracle")
    limit = refs.get("pole-blind", {}).get("max_targets", "?")
    return (
        f"after {result.steps} steps: success {result.final_success_rate:.2f} "
        f"(best {result.best_success_rate:.2f}; late success {result.late_success_rate:.2f}, "
        f"the mean of the last {LATE_EPOCHS} evaluations), "
        f"mean reward {result.final_mean_reward:+.2f}\n"
        f"reference agents on the same seeded {limit}-target episodes: random "
        f"{rate('random'):.2f}, pole-blind walker {blind:.2f}, scripted oracle {oracle:.2f}\n"
        f"{result.steps_per_second:.0f} env steps/s; run in {result.run_dir}"
    )
