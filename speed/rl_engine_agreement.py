"""Do the two TD3 engines learn alike? Two experiment folders of the same setups, side by side.

Usage::

    python speed/rl_engine_agreement.py --batched runs/experiment-latent --sb3 runs/experiment-sb3 \
        --setups oracle-observation,range-vae-small-objects

Reads each folder's ``curves.csv`` (written by ``lidar-nav experiment``; one made with the batched
engine, one with ``--engine sb3``, same settings otherwise) and compares each setup over the env
steps both reached: per seed the epochs until solved (success >= 0.9) and the *late success*
(the mean success of the last 5 common epochs), and Welch's t-test of the late successes across
seeds (a large p: no difference the seeds can show). Writes ``<out>.md``, ``<out>.json`` and
``<out>.png`` (mean success with the min-max band over seeds, one panel per setup).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from lidar_nav_envs import plotting
from lidar_nav_envs.experiment import (
    LATE_EPOCHS,
    SOLVED_SUCCESS,
    SuccessCurves,
    late_success_test,
    success_by_seed,
)

from _record import command_line, write_results

ROOT = Path(__file__).resolve().parents[1]


def read_curves(folder: Path, setup: str) -> SuccessCurves:
    """``{seed: {env steps: success}}`` of one setup in an experiment folder."""
    path = folder / "curves.csv"
    if not path.exists():
        raise SystemExit(f"{path} not found: is {folder} a lidar-nav experiment folder?")
    with path.open() as handle:
        curves = success_by_seed(list(csv.DictReader(handle)), setup)
    if not curves:
        raise SystemExit(f"{path} holds no setup {setup!r}")
    return curves


def compare(batched: SuccessCurves, sb3: SuccessCurves) -> dict:
    """The figures of one setup over the env steps that every seed of both engines reached."""
    steps = sorted(set.intersection(*(set(c) for c in [*batched.values(), *sb3.values()])))
    test = late_success_test(batched, sb3, steps[-LATE_EPOCHS:])

    def figures(curves: SuccessCurves, late: list[float]) -> dict:
        return {
            "seeds": sorted(curves),
            "steps_until_solved": [
                next((n for n in steps if curve[n] >= SOLVED_SUCCESS), None)
                for curve in curves.values()
            ],
            "late_success": late,
        }

    return {
        "steps": steps,
        "batched": figures(batched, test["a_late_success"]),
        "sb3": figures(sb3, test["b_late_success"]),
        "difference": test["difference"],
        "welch_p": test["welch_p"],
    }


def plot(results: dict, curves: dict, path: Path) -> None:
    if not plotting.plotting_available():
        return
    figure, axes = plotting.new_figure(
        1, len(results), figsize=(5.0 * len(results), 3.6), squeeze=False
    )
    for axis, (setup, figures) in zip(axes[0], results.items(), strict=True):
        steps = figures["steps"]
        for engine, label in (("batched", "batched engine"), ("sb3", "stable-baselines3")):
            values = np.array([[c[n] for n in steps] for c in curves[setup][engine].values()])
            line = axis.plot(steps, values.mean(axis=0), label=f"{label} ({len(values)} seeds)")
            axis.fill_between(
                steps, values.min(axis=0), values.max(axis=0), color=line[0].get_color(), alpha=0.2
            )
        axis.axhline(SOLVED_SUCCESS, color="gray", linestyle=":", linewidth=1)
        axis.set_title(setup, fontsize=9)
        axis.set_xlabel("environment steps")
        axis.set_ylim(-0.02, 1.02)
        axis.grid(alpha=0.3)
    axes[0][0].set_ylabel("success rate (20 seeded episodes)")
    axes[0][0].legend(fontsize=7, loc="lower right")
    figure.tight_layout()
    plotting.save_figure(path, figure)


def markdown(results: dict, command: str) -> str:
    lines = [
        "# The two TD3 engines on the same setups",
        "",
        f"Command: `{command}`. Same settings (8 envs, batch 128, update-to-data ratio 0.5), "
        "seeds 0-2 each; compared over the env steps both reached. Late success: the mean "
        f"success of the last {LATE_EPOCHS} common epochs; steps until solved: the first "
        f"evaluation with success >= {SOLVED_SUCCESS}.",
        "",
        "| setup | steps compared | engine | steps until solved (per seed) | late success "
        "(per seed) | batched - sb3 | Welch p |",
        "|---|---:|---|---|---|---:|---:|",
    ]
    for setup, r in results.items():
        for engine in ("batched", "sb3"):
            f = r[engine]
            solved = ", ".join("-" if s is None else f"{s:,}" for s in f["steps_until_solved"])
            late = ", ".join(f"{x:.2f}" for x in f["late_success"])
            tail = f"{r['difference']:+.2f} | {r['welch_p']:.2g}" if engine == "batched" else " | "
            lines.append(
                f"| {setup} | {r['steps'][-1]:,} | {engine} | {solved} | "
                f"{np.mean(f['late_success']):.2f} ({late}) | {tail} |"
            )
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--batched", type=Path, required=True, help="experiment folder, batched engine"
    )
    parser.add_argument("--sb3", type=Path, required=True, help="experiment folder, --engine sb3")
    parser.add_argument(
        "--setups", default="oracle-observation,range-vae-small-objects", help="comma-separated"
    )
    parser.add_argument(
        "--out", type=Path, default=ROOT / "results" / "rl_engine_agreement", help="output stem"
    )
    args = parser.parse_args()
    curves, results = {}, {}
    for setup in args.setups.split(","):
        curves[setup] = {
            "batched": read_curves(args.batched, setup),
            "sb3": read_curves(args.sb3, setup),
        }
        results[setup] = compare(curves[setup]["batched"], curves[setup]["sb3"])
    command = command_line(__file__)
    table = markdown(results, command)
    print(table)
    write_results(args.out, table, command, results=results)
    plot(results, curves, args.out.with_suffix(".png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
