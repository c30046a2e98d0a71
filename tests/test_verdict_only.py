"""``bench-encoders --verdict-only``: the board's predicting metric alone, the same value as
the whole benchmark's, timed per encoder, and the verdict on it."""

from __future__ import annotations

import copy
import json

import pytest

from lidar_nav_envs.board import PACKAGED_BOARD, metrics_of
from lidar_nav_envs.board.records import board_from_record
from lidar_nav_envs.encoder_eval import BenchmarkError, bench_encoders, verdict_only
from lidar_nav_envs.encoder_eval import run as run_module
from lidar_nav_envs.encoder_eval.verdict_only import bench_verdict

ENCODER = "range-vae-simple-k16"
EPISODES = 8


def _board(metric: str, env_id: str = "SimpleRoom-v0"):
    """The packaged board with its predictor's line put on ``metric``."""
    record = copy.deepcopy(json.loads(PACKAGED_BOARD.read_text()))
    record["predictor"]["metric"] = metric
    record["env_id"] = env_id
    record["bench_max_scans"] = None
    return board_from_record(record)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    pytest.importorskip("torch")
    from lidar_nav_envs.datasets import collect, preset

    folder = tmp_path_factory.mktemp("verdict") / "tiny"
    collect(preset("simple", rooms=6, trajectories_per_room=2, max_steps=6), folder)
    return folder


@pytest.fixture(scope="module")
def whole(tiny, tmp_path_factory):
    """The whole benchmark's row of :data:`ENCODER` on the tiny dataset."""
    out = tmp_path_factory.mktemp("whole")
    results = bench_encoders(tiny, [ENCODER], out, progress=False, probe_episodes=EPISODES)
    return results["encoders"][0], out


@pytest.mark.parametrize(
    "metric",
    ["pole_gain_mlp", "pole_gain_ridge", "target_probe_r2", "reward_auc_linear",
     "reconstruction_mse"],
)  # fmt: skip
def test_the_verdicts_metric_is_the_whole_benchmarks(metric, tiny, whole, tmp_path, monkeypatch):
    row, whole_out = whole
    monkeypatch.setattr(verdict_only, "read_board", lambda: _board(metric))
    (tmp_path / "probe_set.npz").write_bytes((whole_out / "probe_set.npz").read_bytes())
    results = bench_verdict(tiny, [ENCODER], tmp_path, progress=False, probe_episodes=EPISODES)
    found = results["encoders"][0]
    assert results["metric"] == metric
    assert metrics_of(found)[metric] == pytest.approx(metrics_of(row)[metric], rel=1e-9)
    assert found["verdict"]["metric"] == metric
    assert found["verdict_cpu_seconds"] > 0 and results["dataset_cpu_seconds"] >= 0
    low, high = found["predicted_interval"]
    assert low <= found["predicted_late_success"] <= high
    written = json.loads((tmp_path / "verdict.json").read_text())
    assert written["encoders"][0]["predicted_late_success"] == found["predicted_late_success"]
    assert f"| {ENCODER} |" in (tmp_path / "verdict.md").read_text()


def test_the_cli_prints_the_verdict_and_its_cost(tiny, tmp_path, monkeypatch, capsys):
    from lidar_nav_envs import board as board_package
    from lidar_nav_envs.cli import main

    board = _board("pole_gain_mlp")
    monkeypatch.setattr(verdict_only, "read_board", lambda: board)
    monkeypatch.setattr(board_package, "read_board", lambda: board)
    arguments = ["--dataset", str(tiny), "--encoders", ENCODER, "--out", str(tmp_path)]
    assert main(["bench-encoders", *arguments, "--verdict-only", "--no-fast-cpu"]) == 0
    printed = capsys.readouterr().out
    assert f"  {ENCODER}: predicted late success" in printed
    assert f"  {ENCODER}: pole_gain_mlp in " in printed and "CPU-s" in printed
    assert not (tmp_path / "results.json").exists()


def test_verdict_only_refuses_what_it_cannot_do_in_one_line(tiny, tmp_path, monkeypatch, capsys):
    from lidar_nav_envs.cli import main

    arguments = ["--dataset", str(tiny), "--encoders", ENCODER, "--out", str(tmp_path)]
    assert main(["bench-encoders", *arguments, "--verdict-only", "--no-agent-probes"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "--verdict-only" in error[0] and "--no-agent-probes" in error[0]
    monkeypatch.setattr(
        verdict_only, "read_board", lambda: _board("pole_gain_mlp", "ClutteredRoom-v0")
    )
    with pytest.raises(BenchmarkError, match="the encoder board is of ClutteredRoom-v0"):
        bench_verdict(tiny, [ENCODER], tmp_path, progress=False)


def test_the_pole_baseline_is_scored_once_and_the_same(tiny):
    from lidar_nav_envs.encoder_eval.splits import load_splits

    splits = load_splits(tiny, None, 0)
    both = run_module.pole_truth(splits, 0)
    mlp_only = run_module.pole_truth(splits, 0, kinds=("mlp",))
    assert set(both.baseline_scores) == {"ridge", "knn", "mlp"}
    assert mlp_only.baseline_scores == {"mlp": both.baseline_scores["mlp"]}


def test_baseline_scores_of_other_kinds_are_scored_not_left_out(tiny):
    from lidar_nav_envs.encoder_eval.pole import pole_information
    from lidar_nav_envs.encoder_eval.splits import load_splits

    splits = load_splits(tiny, None, 0)
    mlp_only = run_module.pole_truth(splits, 0, kinds=("mlp",))
    latents = {name: split.ranges[:, ::90] for name, split in splits.named()}
    targets = {name: split.target_relative for name, split in splits.named()}
    arguments = (latents, mlp_only.baselines, targets)
    kinds = ("ridge", "mlp")
    given = pole_information(
        *arguments, kinds=kinds, baseline_scores=mlp_only.baseline_scores,
        rng=run_module.pole_probe_rng(0),
    )  # fmt: skip
    scored = pole_information(*arguments, kinds=kinds, rng=run_module.pole_probe_rng(0))
    assert given.ridge == scored.ridge and given.mlp == scored.mlp
    assert given.gain("ridge") == pytest.approx(scored.gain("ridge"))


def test_a_pole_gain_verdict_needs_a_validation_split(tiny, tmp_path):
    import dataclasses

    from lidar_nav_envs.board.metrics import BOARD_METRICS
    from lidar_nav_envs.encoder_eval.splits import load_splits

    splits = dataclasses.replace(load_splits(tiny, None, 0), validation=None)
    metric = next(m for m in BOARD_METRICS if m.name == "pole_gain_mlp")
    with pytest.raises(BenchmarkError, match="has none"):
        verdict_only._dataset_part(metric, splits, tmp_path, seed=0, episodes=8, progress=False)
