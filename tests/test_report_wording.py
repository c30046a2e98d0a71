"""The package's generated wording speaks the words of docs/vocabulary.md: the scripted
``--agent pole-blind`` is the *pole-blind walker*, the learned agents without the pole the
*learned pole-blind control*; "pole-blind" never stands alone in a summary."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import pytest

from lidar_nav_envs.experiment.reporting import report_again
from lidar_nav_envs.rl import RunResult, summarize

ROOT = Path(__file__).resolve().parents[1]
REFERENCES = {
    "pole-blind": {"success_rate": 0.25, "mean_reward": 0.05, "max_targets": 20},
    "random": {"success_rate": 0.05, "mean_reward": -0.9, "max_targets": 20},
    "scripted-oracle": {"success_rate": 1.0, "mean_reward": 1.0, "max_targets": 20},
}
ALONE = re.compile(r"(?<![\w-])pole-blind(?![\w-]| walker| control)")
"""``pole-blind`` as a word of its own: not ``learned-pole-blind``, ``NAME-pole-blind``, the
pole-blind walker or a (learned) pole-blind control."""


def test_the_training_summary_names_the_pole_blind_walker():
    result = RunResult(
        run_dir=Path("runs/x"),
        steps=4000,
        final_success_rate=0.5,
        final_mean_reward=0.4,
        best_success_rate=0.6,
        references=REFERENCES,
        steps_per_second=100.0,
        late_success_rate=math.nan,
    )
    text = summarize(result)
    assert "pole-blind walker 0.25" in text
    assert not ALONE.search(text), text


def _experiment(folder: Path) -> Path:
    """A two-setup experiment folder as a finished run leaves it (curves, record, summary)."""
    rows = ["setup,seed,epoch,steps,mean_reward,success_rate"]
    curves = {"range-vae-small-objects": (0.5, 0.9), "learned-pole-blind": (0.4, 0.4)}
    for setup, rates in curves.items():
        for seed in (0, 1):
            for epoch, rate in enumerate(rates, start=1):
                success = rate + seed / 20
                rows.append(f"{setup},{seed},{epoch},{epoch * 2000},{rate - 0.1},{success}")
    folder.mkdir()
    (folder / "curves.csv").write_text("\n".join(rows) + "\n")
    base = {
        "env_id": "SimpleRoom-v0",
        "engine": "batched",
        "observation": "latent",
        "total_steps": 4000,
        "eval_episodes": 20,
        "epoch_steps": 2000,
        "goal_in_observation": False,
    }
    setups = {"learned-pole-blind": {"target_in_scan": False}, "range-vae-small-objects": {}}
    (folder / "experiment.json").write_text(json.dumps({"base": base, "setups": setups}))
    (folder / "summary.json").write_text(json.dumps({"references": REFERENCES}))
    return folder


def test_the_experiment_summary_names_the_walker_and_the_learned_control(tmp_path):
    folder = _experiment(tmp_path / "experiment")
    summary = report_again(folder)
    text = (folder / "summary.md").read_text()
    assert "pole-blind walker success 0.25" in text
    assert "scripted oracle success 1.00" in text
    assert "against the learned pole-blind control" in text
    assert not ALONE.search(text), ALONE.search(text)
    assert summary["range-vae-small-objects"]["seeds_solved"] == 2
    assert "| range-vae-small-objects | batched | 4,000 | 2/2 |" in text


def test_a_record_from_before_the_engines_reports_stable_baselines3(tmp_path):
    folder = _experiment(tmp_path / "experiment")
    record = json.loads((folder / "experiment.json").read_text())
    del record["base"]["engine"]
    (folder / "experiment.json").write_text(json.dumps(record))
    report_again(folder)
    assert "| learned-pole-blind | sb3 | 4,000 |" in (folder / "summary.md").read_text()


def test_a_folder_without_curves_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no curves\.csv"):
        report_again(tmp_path)


@pytest.mark.parametrize(
    "name", ["experiment", "experiment_latent", "experiment_latent_10seeds", "experiment_sb3"]
)
def test_the_committed_summaries_are_what_the_report_writes_today(name, tmp_path):
    """The committed experiments' summary.md is the report of their curves.csv as this version
    writes it (``report_again``): no old words, no hand edits."""
    folder = tmp_path / name
    folder.mkdir()
    for file in ("curves.csv", "experiment.json", "summary.json"):
        shutil.copy(ROOT / "results" / name / file, folder / file)
    report_again(folder)
    committed = (ROOT / "results" / name / "summary.md").read_text()
    assert committed == (folder / "summary.md").read_text()
    assert not ALONE.search(committed), ALONE.search(committed)
