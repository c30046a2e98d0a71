"""The board's table and figures: ``board.md`` (included by ``docs/results/board.md``) and two
scatter plots of late success, against reconstruction MSE (the pitfall) and against the best
metric (what predicts the agent).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from lidar_nav_envs import plotting
from lidar_nav_envs.board.statistics import mean_loo_error
from lidar_nav_envs.io import write_text

FIGURES = {"mse": "late_success_vs_mse.png", "best": "late_success_vs_best_metric.png"}
"""The figures' file names in the board's folder."""


def _number(value: Any, spec: str = ".2f") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return format(value, spec)


SHOWN_METRICS: dict[str, tuple[str, ...]] = {
    "SimpleRoom-v0": (
        "reconstruction_mse", "pole_gain_ridge", "expert_action_r2_ridge", "reward_auc_linear",
    ),
    "ClutteredRoom-v0": (
        "reconstruction_mse", "collision_auc_linear", "expert_action_gain_goal_observed",
    ),
}  # fmt: skip
"""The metrics in a board's member table, by its env (the best metric is added): in
ClutteredRoom-v0 with the goal observed, what the scan adds to the goal (the obstacles)."""


def board_table(record: dict[str, Any]) -> str:
    """The board as markdown: the members by late success with their headline metrics, the
    correlations of every metric the board measured (those it did not are named), and the
    predictor's error."""
    predictor = record.get("predictor") or {}
    best = predictor.get("metric")
    env_id = record.get("env_id", "SimpleRoom-v0")
    shown = list(SHOWN_METRICS.get(env_id, SHOWN_METRICS["SimpleRoom-v0"]))
    if best and best not in shown:
        shown.append(best)
    control = record["control"]
    lines = [
        f"{len(record['encoders'])} {env_id} encoders; the "
        f"paper's latent-only TD3 on each, {record['budget_steps']:,} env steps x "
        f"{len(record['seeds'])} seeds; late success = {record['agent']['late_success']}; AUC = "
        f"the mean success over all evaluations. {_control_what(record).capitalize()} "
        f"({control['name']}): late success {control['late_success']:.2f}.",
        "",
        "| encoder | late success (per seed) | AUC | "
        + " | ".join(name.replace("_", " ") for name in shown)
        + " | bench CPU-s | agents s |",
        "|---|---|---:|" + "---:|" * len(shown) + "---:|---:|",
    ]
    for row in sorted(record["encoders"], key=lambda r: -r["late_success"]):
        seeds = ", ".join(f"{v:.2f}" for v in row["late_success_per_seed"])
        metrics = " | ".join(
            _number(row["metrics"].get(name), ".0f" if name == "reconstruction_mse" else ".2f")
            for name in shown
        )
        lines.append(
            f"| {row['encoder']} | {row['late_success']:.2f} ({seeds}) | {row['auc']:.2f} | "
            f"{metrics} | {_number(row.get('bench_cpu_seconds'), '.0f')} | "
            f"{_number(row.get('agent_seconds'), '.0f')} |"
        )
    lines += [
        "",
        "| metric | Spearman's rho [95 % bootstrap interval] | Kendall's tau | encoders | "
        "cost | what it measures |",
        "|---|---|---:|---:|---|---|",
    ]
    measured = [c for c in record["correlations"] if c["n"]]
    for c in sorted(measured, key=lambda c: -abs(_finite(c["spearman"]))):
        interval = f"[{_number(c['ci'][0])}, {_number(c['ci'][1])}]"
        lines.append(
            f"| {c['metric']} | {_number(c['spearman'])} {interval} | {_number(c['kendall'])} "
            f"| {c['n']} | {c['cost']} | {c['definition']} |"
        )
    reliability = record.get("seed_reliability")
    if reliability:
        lines += [
            "",
            f"Seed reliability: the seeds rank the members alike with Spearman's rho "
            f"{_number(reliability['between_seeds'])} (mean over the pairs of seeds); the mean "
            f"over {reliability['seeds']} seeds has a reliability of "
            f"{_number(reliability['of_mean'])} (Spearman-Brown), so no metric can "
            f"rank the late success above about {_number(reliability['ceiling'])}"
            f"{_seeds_needed(reliability)}.",
        ]
    unmeasured = [c["metric"] for c in record["correlations"] if not c["n"]]
    if unmeasured:
        lines += ["", f"Not measured on this board's members: {', '.join(unmeasured)}."]
    if predictor:
        lines += [
            "",
            f"Predictor: late success = {predictor['slope']:.3f} x {best} "
            f"{predictor['intercept']:+.3f} (clipped to [0, 1]); leave-one-encoder-out mean "
            f"absolute error {predictor['loo_mean_absolute_error']:.3f} (with the metric chosen "
            f"again without each encoder: "
            f"{_number(predictor.get('selection_loo_mean_absolute_error'), '.3f')}); {best} on "
            f"the board "
            f"spans [{predictor['metric_range'][0]:.3g}, {predictor['metric_range'][1]:.3g}]; "
            f"the board's mean for every encoder (no metric) errs by "
            f"{_mean_error(record):.3f} (leave-one-encoder-out).",
        ]
    cost = record.get("cost") or {}
    if cost.get("agent_over_bench"):
        lines += ["", _cost_sentence(cost, best)]
    return "\n".join(lines) + "\n"


def _mean_error(record: dict[str, Any]) -> float:
    return mean_loo_error([row["late_success"] for row in record["encoders"]])


def _seeds_needed(reliability: dict[str, Any]) -> str:
    """Where the ceiling is below the one ``board.json`` asks about: how many seeds would lift
    it there."""
    wanted = reliability.get("seeds_for_ceiling") or {}
    ceiling = reliability.get("ceiling")
    if not wanted or ceiling is None or ceiling >= wanted["ceiling"]:
        return ""
    if wanted["seeds"] is None:
        return f"; no number of seeds would lift it to {wanted['ceiling']:g}"
    return f"; about {wanted['seeds']} seeds per member would lift it to {wanted['ceiling']:g}"


KIND_WORDS = {"ranges": "range", "image": "image"}
"""An encoder's input kind as the board's prose says it."""


def _cost_sentence(cost: dict[str, Any], best: str | None) -> str:
    """The board page's cost line: the agents, the whole benchmark and the predictor's metric
    (per input kind where ``--verdict-only`` timed it)."""
    text = (
        f"Cost, medians over the members: the agents {cost['agent_seconds_median']:.0f} s "
        f"(the three seeds trained together on one core); one encoder's whole benchmark "
        f"{cost['bench_cpu_seconds_median']:.1f} CPU-s ({cost['agent_over_bench']:.0f}x "
        "cheaper)"
    )
    if cost.get("predictor_part") != "verdict_cpu_seconds":
        return (
            f"{text}, the part that computes {best} "
            f"{cost['predictor_cpu_seconds_median']:.1f} CPU-s "
            f"({cost['agent_over_predictor']:.0f}x cheaper)."
        )
    kinds = [
        f"{KIND_WORDS.get(kind, kind)} encoders {k['predictor_cpu_seconds_median']:.1f} CPU-s "
        f"against agents of "
        f"{k['agent_seconds_median']:.0f} s ({k['agent_over_predictor']:.0f}x cheaper)"
        for kind, k in (cost.get("by_input_kind") or {}).items()
        if k.get("agent_over_predictor")
    ]
    return (
        f"{text}; {best} alone (`bench-encoders --verdict-only`: the encoder's latents and the "
        f"probe) {cost['predictor_cpu_seconds_median']:.1f} CPU-s per encoder "
        f"({cost['agent_over_predictor']:.0f}x cheaper; {'; '.join(kinds)}), and "
        f"{cost['dataset_cpu_seconds']:.1f} CPU-s once for the dataset, whatever the number of "
        "encoders."
    )


def _control_what(record: dict[str, Any]) -> str:
    return record["control"].get("what", "learned pole-blind control")


def readme_sentences(record: dict[str, Any]) -> str:
    """The README's two sentences of the board's result, written from ``board.json`` (a test
    checks the README says them)."""
    by_metric = {c["metric"]: c for c in record["correlations"]}
    mse = by_metric["reconstruction_mse"]
    predictor = record["predictor"]
    best = by_metric[predictor["metric"]]
    cost = record["cost"]
    per_encoder = (
        " per encoder (`bench-encoders --verdict-only`)"
        if cost.get("predictor_part") == "verdict_cpu_seconds"
        else ""
    )
    return (
        f"On a board of {len(record['encoders'])} SimpleRoom-v0 encoders, each with its agent "
        f"trained ({record['budget_steps']:,} steps x {len(record['seeds'])} seeds), "
        f"reconstruction MSE ranks the agents' late success with Spearman's rho "
        f"{_number(mse['spearman'])} [{_number(mse['ci'][0])}, {_number(mse['ci'][1])}] "
        f"({mse['n']} encoders with a decoder), while {predictor['metric']} ranks it with "
        f"{_number(best['spearman'])} [{_number(best['ci'][0])}, {_number(best['ci'][1])}] and "
        f"predicts it within {predictor['loo_mean_absolute_error']:.2f} (leave-one-encoder-out "
        f"mean absolute error; "
        f"{_number(predictor.get('selection_loo_mean_absolute_error'))} with the metric chosen "
        f"again without each encoder) at {cost['predictor_cpu_seconds_median']:.1f} CPU-seconds"
        f"{per_encoder}, {cost['agent_over_predictor']:.0f}x cheaper than the agent runs. "
        "`lidar-nav bench-encoders` prints that prediction for your encoder, with its interval "
        "and its place on the board."
    )


def readme_sentences_without_verdict(record: dict[str, Any]) -> str:
    """The README's sentences of a board that gives no verdict, as no cheap metric ranks its
    members surely (the ClutteredRoom board), written from ``board.json`` (a test checks the
    README says them): the control and the members' span, how the encoder that reconstructs
    best does, reconstruction MSE's and the best metric's rho beside the seeds' ceiling, and
    the predictor's error beside the board mean's."""
    by_metric = {c["metric"]: c for c in record["correlations"]}
    mse = by_metric["reconstruction_mse"]
    predictor = record["predictor"]
    best = by_metric[predictor["metric"]]
    control = record["control"]
    rows = record["encoders"]
    above = sum(row["late_success"] > control["late_success"] for row in rows)
    sharpest = min(
        (row for row in rows if row["metrics"].get("reconstruction_mse") is not None),
        key=lambda row: row["metrics"]["reconstruction_mse"],
    )
    place = sorted(-row["late_success"] for row in rows).index(-sharpest["late_success"]) + 1

    def rho(c: dict[str, Any]) -> str:
        return f"{_number(c['spearman'])} [{_number(c['ci'][0])}, {_number(c['ci'][1])}]"

    return (
        f"On a board of {len(rows)} {record['env_id']} encoders with the goal observed "
        f"({record['budget_steps']:,} steps x {len(record['seeds'])} seeds), {above} agents "
        f"beat the {control['name']} control ({control['late_success']:.2f}; the "
        f"members {min(r['late_success'] for r in rows):.2f}-"
        f"{max(r['late_success'] for r in rows):.2f}); the encoder that reconstructs best, "
        f"{sharpest['encoder']} (MSE {sharpest['metrics']['reconstruction_mse']:.0f}), comes "
        f"{place} of {len(rows)} ({sharpest['late_success']:.2f}), and reconstruction MSE ranks "
        f"the late success with Spearman's rho {rho(mse)} ({mse['n']} encoders with a decoder). "
        f"No cheap metric ranks it surely (the best, {best['metric']}, {rho(best)}, where the "
        f"seeds would allow about {_number(record['seed_reliability']['ceiling'])}), and its "
        f"predictor errs by {predictor['loo_mean_absolute_error']:.3f} against "
        f"{_mean_error(record):.3f} for the board's mean, so `bench-encoders` gives no "
        f"{record['env_id']} verdict."
    )


def _finite(value: Any) -> float:
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else 0.0


def _scatter(record: dict[str, Any], metric: str, path: Path, title: str) -> Path | None:
    rows = [r for r in record["encoders"] if r["metrics"].get(metric) is not None]
    if not rows:
        return None
    figure, axes = plotting.new_figure(figsize=(6.4, 4.4))
    for kind, marker in (("image", "s"), ("ranges", "o")):
        mine = [r for r in rows if r.get("input_kind") == kind]
        axes.scatter(
            [r["metrics"][metric] for r in mine],
            [r["late_success"] for r in mine],
            marker=marker,
            label=f"{kind} input",
        )
    for r in rows:
        axes.annotate(
            r["encoder"], (r["metrics"][metric], r["late_success"]), fontsize=6, alpha=0.7
        )
    control = record["control"]["late_success"]
    axes.axhline(control, color="grey", linestyle="--", label=_control_what(record))
    correlation = next(c for c in record["correlations"] if c["metric"] == metric)
    axes.set_title(
        f"{title}: Spearman {_number(correlation['spearman'])} "
        f"[{_number(correlation['ci'][0])}, {_number(correlation['ci'][1])}]",
        fontsize=9,
    )
    axes.set_xlabel(metric.replace("_", " "))
    axes.set_ylabel(f"late success ({record['budget_steps']:,} steps)")
    axes.legend(fontsize=7)
    figure.tight_layout()
    return plotting.save_figure(path, figure)


def write_board_report(record: dict[str, Any], folder: str | os.PathLike) -> list[Path]:
    """``board.md`` and, where matplotlib is installed, both figures into ``folder``."""
    folder = Path(folder)
    written = [write_text(folder / "board.md", board_table(record))]
    if not plotting.plotting_available():
        return written
    best = (record.get("predictor") or {}).get("metric")
    pitfall = _scatter(record, "reconstruction_mse", folder / FIGURES["mse"], "The pitfall")
    written += [p for p in (pitfall,) if p]
    if best:
        found = _scatter(record, best, folder / FIGURES["best"], "The best cheap metric")
        written += [p for p in (found,) if p]
    return written


__all__ = [
    "FIGURES",
    "SHOWN_METRICS",
    "board_table",
    "readme_sentences",
    "readme_sentences_without_verdict",
    "write_board_report",
]
