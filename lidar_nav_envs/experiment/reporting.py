"""The experiment's report: per-setup summaries (epochs until solved, final and late success,
forgetting drops, the comparison with the learned control), ``curves.csv``, ``curves.png``
and ``summary.md`` / ``summary.json``, all read from the runs' evaluation logs in ``<out>``."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs import plotting
from lidar_nav_envs.experiment.jobs import Job, seed_folders
from lidar_nav_envs.experiment.setups import LEARNED_CONTROL, control_of, is_control
from lidar_nav_envs.io import read_csv_rows, write_csv_rows, write_json, write_text
from lidar_nav_envs.rl import END_TO_END_ENCODERS, run_identity
from lidar_nav_envs.success import LATE_EPOCHS, SOLVED_SUCCESS, late_success

REFERENCE_NAMES = {
    "random": "random",
    "pole-blind": "pole-blind walker",
    "scripted-oracle": "scripted oracle",
}
"""The reference agents (``lidar-nav evaluate --agent NAME``) as the results name them."""
CURVE_FIELDS = ["setup", "seed", "epoch", "steps", "mean_reward", "success_rate"]


def _curves(jobs: Sequence[Job]) -> list[dict[str, Any]]:
    rows = []
    for setup, seed, folder in seed_folders(jobs):
        for row in read_csv_rows(folder / "evaluations.csv"):  # [] where the seed has none
            rows.append(
                {
                    "setup": setup,
                    "seed": seed,
                    "epoch": int(row["epoch"]),
                    "steps": int(row["steps"]),
                    "mean_reward": float(row["mean_reward"]),
                    "success_rate": float(row["success_rate"]),
                }
            )
    return rows


def summarize_setup(
    success_by_seed: list[list[float]],
    rewards_by_seed: list[list[float]],
    threshold: float = SOLVED_SUCCESS,
) -> dict[str, Any]:
    """Per-seed epochs until solved, final reward and success, late success (the mean of the
    last :data:`LATE_EPOCHS` epochs) and forgetting drops, with their means.

    A seed is *solved* at its first epoch with success >= ``threshold``; a *forgetting drop*
    is an epoch after that whose success falls below ``threshold`` following an epoch at or
    above it (each fall counts once).
    """
    solved_at, drops, final = [], [], []
    for success, rewards in zip(success_by_seed, rewards_by_seed, strict=True):
        first = next((i + 1 for i, s in enumerate(success) if s >= threshold), None)
        solved_at.append(first)
        count = 0
        if first is not None:
            for previous, current in zip(success[first - 1 :], success[first:], strict=False):
                count += previous >= threshold > current
        drops.append(count)
        final.append(rewards[-1] if rewards else math.nan)
    solved = [s for s in solved_at if s is not None]
    final_success = [success[-1] for success in success_by_seed if success]
    late = [late_success(s) for s in success_by_seed if s]
    return {
        "seeds": len(success_by_seed),
        "seeds_solved": len(solved),
        "epochs_until_solved": solved_at,
        "mean_epochs_until_solved": float(np.mean(solved)) if solved else None,
        "final_reward_mean": float(np.mean(final)) if final else math.nan,
        "final_reward_min": float(np.min(final)) if final else math.nan,
        "final_reward_max": float(np.max(final)) if final else math.nan,
        "final_success": final_success,
        "final_success_mean": float(np.mean(final_success)) if final_success else math.nan,
        "late_success": late,
        "late_success_mean": float(np.mean(late)) if late else math.nan,
        "forgetting_drops": drops,
    }


SuccessCurves = dict[int, dict[int, float]]
"""``{seed: {env steps: success rate}}`` of one setup."""


def success_by_seed(rows: Sequence[dict[str, Any]], setup: str) -> SuccessCurves:
    """One setup's success curves from ``curves.csv``-like rows (numbers, not strings)."""
    curves: SuccessCurves = {}
    for r in rows:
        if r["setup"] == setup:
            curves.setdefault(int(r["seed"]), {})[int(r["steps"])] = float(r["success_rate"])
    return curves


def late_success_test(a: SuccessCurves, b: SuccessCurves, steps: Sequence[int]) -> dict[str, Any]:
    """Per seed of ``a`` and of ``b`` the mean success at the env-step counts ``steps`` (seeds
    without all of them left out), and Welch's t-test of ``a``'s against ``b``'s across seeds
    (NaN with fewer than two seeds)."""
    from lidar_nav_envs.encoder_eval.stats import welch_t_test

    def late(curves: SuccessCurves) -> list[float]:
        return [
            float(np.mean([curve[n] for n in steps]))
            for curve in curves.values()
            if all(n in curve for n in steps)
        ]

    first, second = late(a), late(b)
    test = welch_t_test(first, second)
    return {
        "steps": list(steps),
        "a_late_success": first,
        "b_late_success": second,
        "difference": test.mean_a - test.mean_b,
        "welch_p": test.p,
    }


def against_control(
    rows: list[dict[str, Any]], setup: str, control: str = LEARNED_CONTROL
) -> dict[str, Any]:
    """A setup's late success against the learned control's at the same env steps.

    Per seed of either setup: the mean success over the env-step counts of the setup's last
    :data:`LATE_EPOCHS` epochs (the control's evaluations at those counts, so a shorter budget
    is compared with the control at that budget); then Welch's t-test across seeds
    (:func:`late_success_test`).
    """
    mine = success_by_seed(rows, setup)
    steps = sorted({n for curve in mine.values() for n in curve})[-LATE_EPOCHS:]
    test = late_success_test(mine, success_by_seed(rows, control), steps)
    return {
        "steps": steps,
        "setup_late_success": test["a_late_success"],
        "control_late_success": test["b_late_success"],
        "difference": test["difference"],
        "welch_p": test["welch_p"],
    }


def report(jobs: Sequence[Job], out: Path, *, title: str = "") -> dict[str, Any]:
    """Write curves.csv, curves.png, summary.md/json from the runs' evaluation logs."""
    rows = _curves(jobs)
    write_csv_rows(out / "curves.csv", rows, CURVE_FIELDS)
    references = {}
    for _, _, folder in seed_folders(jobs):
        path = folder / "references.json"
        if path.exists():
            references = json.loads(path.read_text())
            break
    if not title and jobs:
        config = jobs[0].config
        title = config.env_id + (", pole position observed" if config.goal_in_observation else "")
    runs = {
        job.setup: {"total_steps": job.config.total_steps, "engine": job.config.engine}
        for job in jobs
    }
    base = jobs[0].config if jobs else None
    recorded = None
    if base is not None:
        recorded = {
            "eval_episodes": base.eval_episodes,
            "epoch_steps": base.epoch_steps,
            "goal_in_observation": base.goal_in_observation,
        }
    return _write_report(rows, runs, recorded, references, out, title)


def report_again(out: Path) -> dict[str, Any]:
    """Write summary.md/json and curves.png of the experiment in ``out`` again from what it
    keeps of its runs: ``curves.csv`` (every evaluation), ``experiment.json`` (the setups'
    budgets and engines) and the reference agents in ``summary.json``; nothing is trained or
    evaluated. A change to the report's wording or figures so reaches a finished experiment."""
    out = Path(out)
    rows = [
        {
            "setup": r["setup"],
            "seed": int(r["seed"]),
            "epoch": int(r["epoch"]),
            "steps": int(r["steps"]),
            "mean_reward": float(r["mean_reward"]),
            "success_rate": float(r["success_rate"]),
        }
        for r in read_csv_rows(out / "curves.csv")
    ]
    if not rows:
        raise FileNotFoundError(f"{out} has no curves.csv with evaluations to report")
    record = json.loads((out / "experiment.json").read_text())
    base = run_identity(record["base"])  # records from before the engines trained with SB3
    runs = {}
    for setup in dict.fromkeys(r["setup"] for r in rows):
        overrides = record["setups"].get(setup, {})
        end_to_end = overrides.get("observation", base["observation"]) in END_TO_END_ENCODERS
        runs[setup] = {
            "total_steps": overrides.get("total_steps", base["total_steps"]),
            "engine": overrides.get("engine") or ("sb3" if end_to_end else base["engine"]),
        }
    references = json.loads((out / "summary.json").read_text()).get("references", {})
    title = base["env_id"] + (", pole position observed" if base["goal_in_observation"] else "")
    return _write_report(rows, runs, base, references, out, title)


def _write_report(
    rows: list[dict[str, Any]],
    runs: dict[str, dict[str, Any]],
    base: dict[str, Any] | None,
    references: dict[str, Any],
    out: Path,
    title: str,
) -> dict[str, Any]:
    """summary.json, summary.md and curves.png of ``rows`` (curves.csv's), ``runs`` (each
    setup's ``total_steps`` and ``engine``, in the report's order) and ``base`` (the experiment's
    ``eval_episodes``, ``epoch_steps`` and ``goal_in_observation``; None: no runs)."""
    setups = list(runs)
    summary: dict[str, Any] = {}
    for setup in setups:
        seeds = sorted({r["seed"] for r in rows if r["setup"] == setup})
        per_seed = [
            [r for r in rows if r["setup"] == setup and r["seed"] == seed] for seed in seeds
        ]
        per_seed = [sorted(p, key=lambda r: r["epoch"]) for p in per_seed]
        summary[setup] = summarize_setup(
            [[r["success_rate"] for r in p] for p in per_seed],
            [[r["mean_reward"] for r in p] for p in per_seed],
        )
    for setup in setups:
        control = control_of(setup, summary)
        if control is not None and setup in summary:
            summary[setup]["against_learned_control"] = {
                "control": control,
                **against_control(rows, setup, control),
            }
    write_json(
        out / "summary.json",
        {"summary": summary, "references": references, "solved_success": SOLVED_SUCCESS},
    )
    write_text(out / "summary.md", _summary_markdown(summary, references, runs, base))
    _plot(rows, setups, references, out / "curves.png", title)
    return summary


def _summary_markdown(
    summary: dict[str, Any],
    references: dict[str, Any],
    runs: dict[str, dict[str, Any]],
    base: dict[str, Any] | None,
) -> str:
    steps = {setup: run["total_steps"] for setup, run in runs.items()}
    engines = {setup: run["engine"] for setup, run in runs.items()}
    lines = [
        "| setup | engine | steps per seed | seeds solved | epochs until solved (per seed) | "
        "final success (per seed) | late success mean (per seed) | final reward mean [min, max] "
        "| forgetting drops (per seed) |",
        "|---|---|---:|---:|---|---|---|---|---|",
    ]
    for setup, s in summary.items():
        epochs = ", ".join("-" if e is None else str(e) for e in s["epochs_until_solved"])
        lines.append(
            f"| {setup} | {engines.get(setup, '')} | {steps.get(setup, 0):,} | "
            f"{s['seeds_solved']}/{s['seeds']} | {epochs} | "
            f"{', '.join(f'{x:.2f}' for x in s['final_success'])} | "
            f"{s['late_success_mean']:.2f} ({', '.join(f'{x:.2f}' for x in s['late_success'])}) | "
            f"{s['final_reward_mean']:+.2f} [{s['final_reward_min']:+.2f}, "
            f"{s['final_reward_max']:+.2f}] | {', '.join(str(d) for d in s['forgetting_drops'])} |"
        )
    compared = {
        k: s["against_learned_control"]
        for k, s in summary.items()
        if "against_learned_control" in s
    }
    if compared:
        lines += [
            "",
            "Late success against the learned pole-blind control (the same agent on scans "
            f"without the target pole: {LEARNED_CONTROL} on the bundled pole encoder, "
            "NAME-pole-blind on a setup's own encoder) at the same env steps, Welch's t-test "
            "across seeds: "
            + "; ".join(
                f"{name} {c['difference']:+.2f} against {c.get('control', LEARNED_CONTROL)} "
                f"(p = {c['welch_p']:.3g}, at {c['steps'][0]:,}-{c['steps'][-1]:,} steps)"
                for name, c in compared.items()
                if c["steps"]
            )
            + ".",
        ]
    if references:
        lines += [
            "",
            "Reference agents on the same evaluation episodes: "
            + ", ".join(
                f"{REFERENCE_NAMES.get(name, name)} success {ref['success_rate']:.2f} "
                f"(reward {ref['mean_reward']:+.2f})"
                for name, ref in references.items()
            )
            + ".",
        ]
    if base is not None:
        lines += [
            "",
            f"Solved: evaluation success >= {SOLVED_SUCCESS} ({base['eval_episodes']} "
            f"seeded episodes); an epoch is {base['epoch_steps']} environment steps; late success: "
            f"the mean success of a seed's last {LATE_EPOCHS} epochs. "
            + (
                "Every setup also observed the pole position (goal_in_observation)."
                if base["goal_in_observation"]
                else "The setups observe their input alone (as in the paper)."
            ),
        ]
    return "\n".join(lines) + "\n"


def _plot(rows, setups, references, path: Path, title: str) -> None:
    if not plotting.plotting_available():
        return
    figure, axis = plotting.new_figure(figsize=(7.0, 4.2), dpi=120)
    # one colour per setup: tab20's ten dark hues, then its light ones; the controls dashed
    from matplotlib import colormaps  # plotting_available() said it is there

    tab20 = colormaps["tab20"]

    def colours(number: int):
        return tab20((2 * number) % 20 + (number // 10) % 2)

    for number, setup in enumerate(setups):
        mine = [r for r in rows if r["setup"] == setup]
        if not mine:
            continue
        epochs = sorted({r["epoch"] for r in mine})
        values = [[r["mean_reward"] for r in mine if r["epoch"] == e] for e in epochs]
        mean = [float(np.mean(v)) for v in values]
        line = axis.plot(
            epochs,
            mean,
            color=colours(number),
            linestyle="--" if is_control(setup) else "-",
            label=f"{setup} ({len({r['seed'] for r in mine})} seeds)",
        )
        axis.fill_between(
            epochs,
            [min(v) for v in values],
            [max(v) for v in values],
            color=line[0].get_color(),
            alpha=0.2,
        )
    for name, ref in references.items():
        axis.axhline(ref["mean_reward"], color="gray", linestyle=":", linewidth=1)
        axis.annotate(
            REFERENCE_NAMES.get(name, name),
            (1, ref["mean_reward"]),
            fontsize=7,
            color="gray",
            xytext=(2, 2),
            textcoords="offset points",
        )
    axis.set_xlabel("epoch")
    axis.set_ylabel("mean reward (seeded evaluation episodes)")
    axis.set_ylim(-1.05, 1.05)
    axis.set_title(
        "TD3 reward over epochs: mean and min-max over seeds" + (f"\n{title}" if title else "")
    )
    axis.legend(fontsize=7, loc="lower right")
    axis.grid(alpha=0.3)
    figure.tight_layout()
    plotting.save_figure(path, figure)
