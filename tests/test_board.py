"""The encoder board: its members that are not VAEs, its statistics, its file and its verdict."""

from __future__ import annotations

import json
import math
import os
import random
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from lidar_nav_envs.board import (
    BOARD_METRICS,
    PACKAGED_BOARD,
    BoardError,
    metrics_of,
    read_board,
    verdict,
    verdict_lines,
)
from lidar_nav_envs.board.build import build_board
from lidar_nav_envs.board.records import board_from_record
from lidar_nav_envs.board.report import board_table
from lidar_nav_envs.board.statistics import (
    best_metric,
    calibrate,
    mean_loo_error,
    rank_correlation,
    seed_reliability,
    selection_loo_error,
)
from lidar_nav_envs.board.verdict import board_summary, verdict_entry
from lidar_nav_envs.scan_features import RandomProjection, ScanBlind, SectorMean, SectorMinimum

ROOT = Path(__file__).resolve().parents[1]

# -- members that are not VAEs ---------------------------------------------------------------


def test_sector_features_are_the_minimum_and_mean_of_each_sector():
    ranges = np.arange(1, 13, dtype=np.float32).reshape(1, 12) / 2  # 0.5 .. 6.0 m
    ranges[0, 4] = 0.0  # no return: counts as max_range
    low, _ = SectorMinimum(sectors=3, max_range=10.0).encode(ranges)
    mean, std = SectorMean(sectors=3, max_range=10.0).encode(ranges)
    np.testing.assert_allclose(low, [[0.5, 3.0, 4.5]])
    np.testing.assert_allclose(mean, [[1.25, (10.0 + 3.0 + 3.5 + 4.0) / 4, 5.25]])
    assert std.shape == (1, 3) and not std.any()


def test_fixed_maps_refuse_bad_arguments_in_one_line():
    with pytest.raises(ValueError, match=r"SectorMinimum\.sectors"):
        SectorMinimum(sectors=0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'sector'"):
        SectorMinimum(sector=4)
    with pytest.raises(ValueError, match="drawn for 1080 beams, got 10"):
        RandomProjection().encode(np.ones((2, 10), np.float32))


def test_random_projection_is_the_same_for_a_seed_and_leaves_global_rngs_alone():
    # the global generators are what this test checks: numpy's legacy global API on purpose
    np.random.seed(5)  # noqa: NPY002
    random.seed(5)
    expected = np.random.rand(), random.random()  # noqa: NPY002
    np.random.seed(5)  # noqa: NPY002
    random.seed(5)
    scans = np.linspace(0.2, 9.0, 2 * 1080, dtype=np.float32).reshape(2, 1080)
    first, _ = RandomProjection(seed=3).encode(scans)
    assert (np.random.rand(), random.random()) == expected  # noqa: NPY002
    np.testing.assert_array_equal(first, RandomProjection(seed=3).encode(scans)[0])
    assert not np.allclose(first, RandomProjection(seed=4).encode(scans)[0])


@pytest.mark.parametrize(
    "spec",
    [
        "lidar_nav_envs.scan_features:SectorMinimum",
        "lidar_nav_envs.scan_features:RandomProjection",
        "lidar_nav_envs.models.untrained:untrained_range_vae",
    ],
)
def test_members_that_are_not_vaes_plug_into_the_latent_observation(spec):
    env = gym.make("SimpleRoom-v0", observation="latent", encoder=spec)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (16,) and np.isfinite(obs).all()
    env.close()


def test_the_scan_blind_map_leaves_the_agent_the_goal_alone():
    mean, std = ScanBlind(latent_dim=2).encode(np.full((3, 1080), 4.0, np.float32))
    assert mean.shape == std.shape == (3, 2) and not mean.any() and not std.any()
    with pytest.raises(ValueError, match=r"ScanBlind\.latent_dim"):
        ScanBlind(latent_dim=0)
    env = gym.make(
        "ClutteredRoom-v0", observation="latent", encoder="lidar_nav_envs.scan_features:ScanBlind"
    )
    first, _ = env.reset(seed=0)
    later, *_ = env.step(np.array([1.0, 0.5], np.float32))
    assert not first["latent"].any() and not later["latent"].any()
    assert np.isfinite(first["goal"]).all()
    env.close()


def test_an_untrained_network_is_fixed_by_its_seed_and_leaves_torch_alone():
    torch = pytest.importorskip("torch")
    from lidar_nav_envs.models.untrained import untrained_range_vae

    torch.manual_seed(11)
    expected = torch.rand(1)
    torch.manual_seed(11)
    first = untrained_range_vae(seed=1)
    assert torch.equal(torch.rand(1), expected)
    again, other = untrained_range_vae(seed=1), untrained_range_vae(seed=2)
    weights = [p.detach() for p in first.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(weights, again.parameters(), strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(weights, other.parameters(), strict=True))


# -- statistics ------------------------------------------------------------------------------


def test_rank_correlation_of_a_monotone_metric_is_one_and_of_noise_near_zero():
    pytest.importorskip("scipy")
    x = np.linspace(0, 1, 16)
    perfect = rank_correlation("m", x, x**3)
    assert perfect.spearman == pytest.approx(1.0) and perfect.kendall == pytest.approx(1.0)
    assert perfect.ci[0] == pytest.approx(1.0) and perfect.n == 16
    noise = rank_correlation("n", x, np.random.default_rng(0).permutation(x))
    assert noise.ci[0] < 0 < noise.ci[1]
    # the same seed, the same interval; NaN pairs are left out
    assert rank_correlation("n", x, np.random.default_rng(0).permutation(x)) == noise
    assert rank_correlation("m", np.append(x, np.nan), np.append(x, 0.5)).n == 16
    assert best_metric([noise, perfect]).metric == "m"


def test_seed_reliability_is_one_where_the_seeds_agree_and_near_zero_where_they_are_noise():
    pytest.importorskip("scipy")
    spread = np.linspace(0.0, 1.0, 40)
    agreeing = seed_reliability(np.column_stack([spread, spread**2, np.sqrt(spread)]))
    assert agreeing.between_seeds == pytest.approx(1.0) and agreeing.ceiling == pytest.approx(1.0)
    noise = seed_reliability(np.random.default_rng(0).random((40, 3)))
    assert abs(noise.between_seeds) < 0.2 and noise.ceiling < 0.6
    # a small spread among members beside the seeds' noise: the mean of 3 is surer than one seed
    rng = np.random.default_rng(1)
    some = seed_reliability(spread[:, None] * 0.1 + rng.normal(0.0, 0.03, (40, 3)))
    assert 0.3 < some.between_seeds < some.of_mean < some.ceiling < 1.0
    assert (some.seeds, some.members) == (3, 40)
    # Spearman-Brown: k seeds whose mean reaches the ceiling asked for, none for noise
    needed = some.seeds_for(0.99)
    r = some.between_seeds
    assert needed > 3 and needed * r / (1 + (needed - 1) * r) >= 0.99**2
    assert (needed - 1) * r / (1 + (needed - 2) * r) < 0.99**2
    assert some.seeds_for(0.5) == 1 and agreeing.seeds_for(0.9) == 1
    opposite = seed_reliability(np.column_stack([spread, -spread]))
    assert opposite.ceiling == 0.0 and opposite.seeds_for(0.9) is None
    with pytest.raises(ValueError, match=r"ceiling must lie in \(0, 1\)"):
        some.seeds_for(1.0)
    with pytest.raises(ValueError, match=r"needs \(members >= 4, seeds >= 2\)"):
        seed_reliability(np.zeros((10, 1)))


def test_the_mean_predictor_errs_by_the_spread_of_the_members():
    # each left out of 0, 1, 2, 3 is predicted by the mean of the other three
    expected = np.mean([abs(0 - 2), abs(1 - 5 / 3), abs(2 - 4 / 3), abs(3 - 1)])
    assert mean_loo_error([0.0, 1.0, 2.0, 3.0]) == pytest.approx(expected)
    assert mean_loo_error([0.7, 0.7, 0.7]) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="two or more late successes"):
        mean_loo_error([0.5])


def test_calibration_on_a_line_predicts_it_and_its_interval_covers_the_encoders():
    rng = np.random.default_rng(1)
    x = np.linspace(0.0, 1.0, 20)
    exact = calibrate("m", x, 0.2 + 0.6 * x)
    assert exact.loo_mean_absolute_error == pytest.approx(0.0, abs=1e-9)
    assert exact.predict(0.5)[0] == pytest.approx(0.5)
    y = np.clip(0.2 + 0.6 * x + rng.normal(0, 0.05, x.size), 0, 1)
    noisy = calibrate("m", x, y)
    point, (low, high) = noisy.predict(0.5)
    assert low < point < high and 0.0 <= low and high <= 1.0
    assert 0.01 < noisy.loo_mean_absolute_error < 0.1
    with pytest.raises(ValueError, match="at least 4 encoders"):
        calibrate("m", x[:3], y[:3])


def test_the_recipes_error_chooses_the_metric_again_without_each_encoder():
    pytest.importorskip("scipy")
    x = np.linspace(0.0, 1.0, 12)
    y = 0.2 + 0.6 * x
    noise = np.random.default_rng(2).permutation(x)
    error, chosen = selection_loo_error({"line": x, "noise": noise, "none": [np.nan] * 12}, y)
    assert chosen == ["line"] * 12 and error == pytest.approx(0.0, abs=1e-9)


def test_the_recipes_error_chooses_as_the_board_does_by_the_intervals_lower_bound():
    """A metric of six encoders with the higher rho but a wide interval loses to one of all
    sixteen: choosing by |rho| alone would pick the six-encoder one and predict no other."""
    pytest.importorskip("scipy")
    y = np.linspace(0.0, 1.0, 16)
    many = y.copy()
    for i, j in [(0, 2), (3, 5), (6, 8), (9, 11), (12, 14)]:
        many[[i, j]] = many[[j, i]]
    few = np.full(16, np.nan)
    few[[0, 3, 6, 9, 12, 15]] = y[[0, 3, 9, 6, 12, 15]]
    assert rank_correlation("few", few, y).spearman > rank_correlation("many", many, y).spearman
    error, chosen = selection_loo_error({"few": few, "many": many}, y)
    assert "" not in chosen and chosen.count("many") >= 14 and error < 0.15


# -- the board's file and verdict ------------------------------------------------------------


def _row(pole_gain: float, mse: float | None) -> dict:
    """A bench-encoders results.json encoder row with the fields the board reads."""
    return {
        "name": "",
        "mse": None if mse is None else {"mean": mse},
        "fp": {"mean": 1.0},
        "fn": {"mean": 2.0},
        "pole_information": {"ridge": {"gain": pole_gain}, "knn": {"gain": pole_gain / 2}},
        "probe_target": {"r2": 0.1},
        "expert_action_r2_ridge": pole_gain,
        "bench_cpu_seconds": 3.0,
        "input_kind": "ranges",
        "latent_dim": 16,
    }


def _experiment(folder: Path, setup: str, curves: list[list[float]]) -> None:
    for seed, curve in enumerate(curves):
        run = folder / setup / f"seed-{seed}"
        run.mkdir(parents=True)
        lines = ["epoch,steps,mean_reward,success_rate,wall_seconds"]
        lines += [f"{e},{2000 * e},0.0,{s},{10.0 * e}" for e, s in enumerate(curve, start=1)]
        (run / "evaluations.csv").write_text("\n".join(lines) + "\n")


def _small_board_inputs(tmp_path: Path) -> dict:
    """build_board's arguments for eight members whose late success rises with their pole
    gain, MSE unrelated (their agents' experiment folders under ``tmp_path/agents``)."""
    members, rows = {}, []
    for i in range(8):
        name = f"member-{i}"
        members[name] = f"spec-{i}"
        late = 0.3 + 0.08 * i
        _experiment(tmp_path / "agents" / name, name, [[0.1] + [late] * 5, [0.2] + [late] * 5])
        rows.append({**_row(0.1 * i, mse=float((i * 37) % 8)), "name": f"spec-{i}"})
    _experiment(tmp_path / "agents" / "control", "control", [[0.1, 0.4, 0.5, 0.4, 0.5, 0.45]])
    (tmp_path / "results.json").write_text(json.dumps({"encoders": rows}))
    return {
        "members": {**members, "unfinished": "spec-x"},
        "agents": tmp_path / "agents",
        "bench_results": tmp_path / "results.json",
        "control": "control",
        "budget_steps": 12_000,
        "seeds": (0, 1),
    }


@pytest.fixture
def small_board(tmp_path):
    """Eight members whose late success rises with their pole gain, MSE unrelated."""
    pytest.importorskip("scipy")
    record = build_board(**_small_board_inputs(tmp_path))
    return board_from_record(json.loads(json.dumps(record, allow_nan=False)))  # strict JSON


def test_the_board_builds_again_from_recorded_agent_results_once_their_folders_are_gone(
    tmp_path,
):
    """The agents take hours and their folders are not kept: their recorded results build
    the same board; without them the members are missing, not silently dropped."""
    import shutil

    from lidar_nav_envs.board.build import agent_result

    pytest.importorskip("scipy")
    inputs = _small_board_inputs(tmp_path)
    first = build_board(**inputs)
    names = [row["encoder"] for row in first["encoders"]] + ["control"]
    recorded = json.loads(
        json.dumps({name: agent_result(inputs["agents"] / name, name) for name in names})
    )
    assert recorded["member-0"]["success_per_seed"] == [[0.1] + [0.3] * 5, [0.2] + [0.3] * 5]
    shutil.rmtree(inputs["agents"])
    again = build_board(**inputs, recorded_agents=recorded)
    assert again["encoders"] == first["encoders"] and again["control"] == first["control"]
    assert json.dumps(again["correlations"]) == json.dumps(first["correlations"])  # NaN too
    assert first["control"]["what"] == "learned pole-blind control"
    from lidar_nav_envs.board.report import board_table

    other = build_board(
        **{**inputs, "env_id": "ClutteredRoom-v0"},
        recorded_agents=recorded,
        control_what="scan-blind control",
    )
    assert board_table(other).startswith("8 ClutteredRoom-v0 encoders;")
    assert "Scan-blind control (control): late success 0.45" in board_table(other)
    gone = build_board(
        **{**inputs, "members": {"member-0": "spec-0"}},
        recorded_agents={"control": recorded["control"]},
    )
    assert gone["encoders"] == [] and "holds no evaluations" in gone["missing"]["member-0"]


def test_the_board_correlates_every_metric_and_calibrates_the_best(small_board):
    board = small_board
    assert [row.encoder for row in board.rows] == [f"member-{i}" for i in range(8)]
    assert "unfinished" in board.record["missing"]
    first = board.rows[0]
    assert first.late_success == pytest.approx(0.3) and first.seeds == 2
    assert first.auc == pytest.approx((0.1 + 0.2 + 10 * 0.3) / 12)
    assert first.agent_seconds == 60.0
    assert board.control_late_success == pytest.approx(0.45)
    by_metric = {c["metric"]: c for c in board.correlations}
    assert [c["metric"] for c in board.correlations] == [m.name for m in BOARD_METRICS]
    assert by_metric["pole_gain_ridge"]["spearman"] == pytest.approx(1.0)
    assert abs(by_metric["reconstruction_mse"]["spearman"]) < 0.8
    unmeasured = by_metric["reward_auc_mlp"]  # no member has it: no figure, and the page says so
    assert (
        unmeasured["n"] == 0 and unmeasured["spearman"] is None and unmeasured["ci"] == [None] * 2
    )
    table = board_table(board.record)
    assert "| reward_auc_mlp |" not in table
    assert "Not measured on this board's members: " in table and "reward_auc_mlp" in table
    assert board.predictor is not None
    assert board.predictor.metric in {"pole_gain_ridge", "pole_gain_knn", "expert_action_r2_ridge"}
    assert board.predictor.loo_mean_absolute_error < 0.02
    assert board.record["predictor"]["selection_loo_mean_absolute_error"] < 0.05
    reliability = board.record["seed_reliability"]  # each member's two seeds agree exactly
    assert reliability["seeds"] == 2 and reliability["ceiling"] == pytest.approx(1.0)


def test_the_verdict_predicts_places_and_says_when_it_cannot_be_trusted(small_board):
    metric = small_board.predictor.metric
    gain = {"pole_gain_ridge": 1.0, "pole_gain_knn": 0.5, "expert_action_r2_ridge": 1.0}[metric]
    inside = verdict("mine", {metric: 0.35 * gain}, small_board)
    assert inside.predicted_late_success == pytest.approx(0.58, abs=0.02)
    assert inside.interval[0] <= inside.predicted_late_success <= inside.interval[1]
    assert inside.trusted and inside.below[0] == "member-3" and inside.above[0] == "member-4"
    outside = verdict("far", {metric: 5.0 * gain}, small_board)
    assert not outside.trusted and "outside the board's" in outside.reason
    collapsed = verdict("collapsed", {metric: 0.35 * gain, "active_dims": 0}, small_board)
    assert not collapsed.trusted and "latent is collapsed (0 active dims" in collapsed.reason
    assert verdict("mine", {metric: 0.35 * gain, "active_dims": 3}, small_board).trusted
    missing = verdict("blind", {metric: None}, small_board)
    assert math.isnan(missing.predicted_late_success) and not missing.trusted
    text = "\n".join(verdict_lines([inside, outside, missing], small_board))
    assert "mine: predicted late success 0.58" in text
    assert "too wide to trust" in text and "lidar-nav experiment" in text
    assert "--setup NAME=far" in text and "--steps 12000" in text
    assert "blind: no prediction" in text
    entry = verdict_entry(inside)
    assert entry["predicted_late_success"] == inside.predicted_late_success
    assert entry["predicted_interval"] == list(inside.interval)
    assert entry["verdict"]["trusted"] and "member-3" in entry["verdict"]["place"]
    assert verdict_entry(missing)["predicted_interval"] is None
    assert board_summary(small_board)["members"] == 8


def test_metrics_of_reads_a_bench_row_by_flat_names():
    found = metrics_of(_row(0.25, mse=None))
    assert found["pole_gain_ridge"] == 0.25 and found["pole_gain_knn"] == 0.125
    assert found["reconstruction_mse"] is None and found["reward_auc_mlp"] is None
    assert set(found) == {m.name for m in BOARD_METRICS}


def test_a_file_that_is_not_a_board_is_refused_in_one_line(tmp_path):
    (tmp_path / "board.json").write_text('{"encoders": 3}')
    with pytest.raises(BoardError, match="is not an encoder board"):
        read_board(tmp_path / "board.json")
    with pytest.raises(BoardError, match="cannot read the encoder board"):
        read_board(tmp_path / "missing.json")


def test_the_packaged_board_is_the_committed_one():
    committed = ROOT / "results" / "board" / "board.json"
    if not committed.exists():
        pytest.skip("a source checkout's results/board/board.json (not in an sdist)")
    assert json.loads(PACKAGED_BOARD.read_text()) == json.loads(committed.read_text())
    board = read_board()
    assert len(board.rows) >= 16 and board.predictor is not None


def test_bench_encoders_gives_the_boards_verdict_in_results_and_on_the_terminal(
    small_board, tmp_path, monkeypatch, capsys
):
    from lidar_nav_envs import board as board_package
    from lidar_nav_envs.cli import main
    from lidar_nav_envs.datasets import collect, preset
    from lidar_nav_envs.encoder_eval import run

    monkeypatch.setattr(run, "read_board", lambda: small_board)
    monkeypatch.setattr(board_package, "read_board", lambda: small_board)
    folder = tmp_path / "tiny"
    collect(preset("simple", rooms=4, trajectories_per_room=2, max_steps=4), folder)
    spec = "lidar_nav_envs.scan_features:SectorMinimum"
    out = tmp_path / "out"
    arguments = ["--dataset", str(folder), "--encoders", spec, "--out", str(out)]
    code = main(["bench-encoders", *arguments, "--probe-episodes", "8", "--no-fast-cpu"])
    assert code == 0
    printed = capsys.readouterr().out
    results = json.loads((out / "results.json").read_text())
    row = results["encoders"][0]
    assert {"predicted_late_success", "predicted_interval", "verdict"} <= set(row)
    assert results["board"]["members"] == 8 and results["board"]["note"] is None
    assert "agent verdict (encoder board: 8 SimpleRoom-v0 encoders" in printed
    assert f"  {spec}: " in printed
    assert "Agent verdict: late success predicted from" in (out / "results.md").read_text()
    if row["predicted_interval"] is not None:
        low, high = row["predicted_interval"]
        assert low <= row["predicted_late_success"] <= high


def test_a_dataset_of_another_room_gets_no_verdict_and_says_why(small_board, monkeypatch):
    from lidar_nav_envs.encoder_eval import run

    monkeypatch.setattr(run, "read_board", lambda: small_board)
    rows = [{"name": "x", **_row(0.3, mse=1.0)}]
    entry = run.agent_verdicts(rows, "ClutteredRoom-v0")
    assert "the encoder board is of SimpleRoom-v0" in entry["note"]
    assert rows[0]["predicted_late_success"] is None and rows[0]["predicted_interval"] is None
    entry = run.agent_verdicts(rows, "SimpleRoom-v0")
    assert entry["note"] is None and rows[0]["predicted_late_success"] is not None


def test_the_readme_says_the_boards_result_as_board_json_has_it():
    committed = ROOT / "results" / "board" / "board.json"
    if not committed.exists():
        pytest.skip("a source checkout's results/board/board.json (not in an sdist)")
    from lidar_nav_envs.board.report import board_table, readme_sentences

    record = json.loads(committed.read_text())
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert readme_sentences(record) in readme
    assert (ROOT / "results" / "board" / "board.md").read_text() == board_table(record)


def test_the_board_page_and_readme_say_the_cluttered_board_as_its_board_json_has_it():
    """The ClutteredRoom board's table is its board.json's, and the page's and the README's
    figures (the control, the members' span, the seeds' reliability with and without the
    collapsed latent, the metrics' rho) are those board.json holds."""
    committed = ROOT / "results" / "board" / "cluttered" / "board.json"
    if not committed.exists():
        pytest.skip("a source checkout's results/board/cluttered (not in an sdist)")
    pytest.importorskip("scipy")
    from lidar_nav_envs.board.report import board_table, readme_sentences_without_verdict

    record = json.loads(committed.read_text())
    assert (committed.parent / "board.md").read_text() == board_table(record)
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert readme_sentences_without_verdict(record) in readme
    page = " ".join((ROOT / "docs" / "results" / "board.md").read_text().split())
    rows = record["encoders"]
    active = [row for row in rows if row["metrics"].get("active_dims") != 0]
    collapsed = [row for row in rows if row["metrics"].get("active_dims") == 0]
    assert f"the scan-blind control's {record['control']['late_success']:.2f}" in page
    low, high = (f(row["late_success"] for row in active) for f in (min, max))
    assert f"from {low:.2f} to {high:.2f}" in page
    for row in collapsed:
        assert f"`{row['encoder']}` (0 active dims) reaches {row['late_success']:.2f}" in page
    everyone = record["seed_reliability"]
    among = seed_reliability([row["late_success_per_seed"] for row in active])
    assert (
        f"rho {everyone['between_seeds']:.2f} between the seeds (a ceiling of about "
        f"{everyone['ceiling']:.2f})"
    ) in page
    assert (
        f"without the collapsed latent {among.between_seeds:.2f} (a ceiling of about "
        f"{among.ceiling:.2f}; about {among.seeds_for(0.9)} seeds per member would lift it to 0.9)"
    ) in page
    by_metric = {c["metric"]: c for c in record["correlations"]}
    named = [record["predictor"]["metric"], "reconstruction_mse", "collision_auc_linear"]
    named += ["expert_action_gain_goal_observed", "active_dims"]
    for metric in named:
        c = by_metric[metric]
        assert f"`{metric}` {c['spearman']:.2f} [{c['ci'][0]:.2f}, {c['ci'][1]:.2f}]" in page


def test_the_board_page_says_the_image_recipe_as_its_results_have_it():
    found = ROOT / "results" / "board" / "image_recipe" / "recipe.json"
    if not found.exists():
        pytest.skip("a source checkout's results/board/image_recipe (not in an sdist)")
    rows = {row["member"]: row for row in json.loads(found.read_text())}
    page = " ".join((ROOT / "docs" / "results" / "board.md").read_text().split())
    chain = ["bundled-image-x1000", "image-x1000-then-x100", "image-x1000-then-x100-then-x30"]
    chain.append("image-x1000-then-x100-then-x30-then-x10")
    steps = ", ".join(f"{rows[name]['mse']:.0f}" for name in chain)
    assert f"lowers the MSE ({steps})" in page
    closest, elbo = rows[chain[-1]], rows["bundled-image-vae"]
    above = round(100 * (closest["mse"] / elbo["mse"] - 1))
    assert (
        f"(gain {closest['pole_gain_mlp']:.2f}) at MSE {closest['mse']:.0f}, {above} % above the "
        f"paper-ELBO model's {elbo['mse']:.0f}"
    ) in page
    on_board = {
        row["encoder"]: row
        for row in json.loads((ROOT / "results" / "board" / "board.json").read_text())["encoders"]
    }
    for name, row in rows.items():  # a try that meets the goal is named with its figures
        if row["meets_goal"] and name in on_board:
            seeds = ", ".join(f"{v:.2f}" for v in on_board[name]["late_success_per_seed"])
            late = on_board[name]["late_success"]
            assert f"a late success of {late:.2f} ({seeds} over the seeds)" in page
        if row["meets_goal"]:
            assert (
                f"`{name}`: MSE {row['mse']:.0f} (the paper-ELBO model's {elbo['mse']:.0f}), "
                f"p(pole) {row['pole_probability']:.2f} against p(wall) "
                f"{row['wall_probability']:.2f}, gain {row['pole_gain_mlp']:.2f}"
            ) in page
    elbo_chain = rows["image-elbo-then-x1000-then-x100"]
    assert (
        f"it keeps the pole (gain {elbo_chain['pole_gain_mlp']:.2f}) at MSE {elbo_chain['mse']:.0f}"
    ) in page
    met = any(row["meets_goal"] for row in rows.values())
    assert ("No try met the goal" in page) == (not met)


@pytest.fixture
def board_script(monkeypatch):
    """examples/encoder_board.py, the maintainers' script that makes the board, as a module."""
    import importlib.util

    script = ROOT / "examples" / "encoder_board.py"
    if not script.exists():
        pytest.skip("a source checkout's examples/ (not in an sdist)")
    spec = importlib.util.spec_from_file_location("encoder_board", script)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # its dataclasses look it up
    spec.loader.exec_module(module)
    return module


def test_a_lock_of_a_process_that_is_gone_is_taken_over(board_script, tmp_path, monkeypatch):
    """Two copies of the board script share the work through lock folders; a copy stopped by a
    crash or the end of a session leaves its lock, which the next copy takes over, while a lock
    of a running copy is respected."""
    import subprocess

    monkeypatch.setattr(board_script, "LOCKS", tmp_path / "locks")
    with board_script._claimed("agents:a") as mine:
        assert mine and (tmp_path / "locks" / "agents-a" / "pid").read_text() == str(os.getpid())
        with board_script._claimed("agents:a") as again:
            assert not again  # held by a running process (this one)
    assert not (tmp_path / "locks" / "agents-a").exists()  # released
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    stale = tmp_path / "locks" / "agents-b"
    stale.mkdir(parents=True)
    (stale / "pid").write_text(str(gone.pid))
    with board_script._claimed("agents:b") as mine:
        assert mine
    assert not stale.exists()


def test_each_members_bench_results_are_kept_and_a_build_reads_them(
    board_script, tmp_path, monkeypatch
):
    """A member's ``results.json`` is kept in the repository as it is written (the runs/
    folders go with the machine), a kept member is not benchmarked again, and a build reads
    the kept results beside any only its runs/ folder has."""
    monkeypatch.setattr(board_script, "LOCKS", tmp_path / "locks")
    ran: list[str] = []

    def bench(command, log):
        out = Path(command[command.index("--out") + 1])
        (out / "results.json").write_text(json.dumps({"encoders": [{"name": out.name}]}))
        ran.append(out.name)

    monkeypatch.setattr(board_script, "_run", bench)
    root, kept = tmp_path / "runs" / "bench", tmp_path / "results" / "bench"
    board_script.bench_members({"a": "spec-a", "b": "spec-b"}, "data", root, kept)
    assert (
        ran == ["a", "b"]
        and (kept / "a.json").read_text() == (root / "a" / "results.json").read_text()
    )
    (kept / "b.json").unlink()  # benchmarked, not yet kept: kept now, not run again
    board_script.bench_members({"a": "spec-a", "b": "spec-b"}, "data", root, kept)
    assert ran == ["a", "b"] and (kept / "b.json").is_file()
    only_run = root / "c" / "results.json"
    only_run.parent.mkdir()
    only_run.write_text(json.dumps({"encoders": [{"name": "c"}]}))
    found = board_script._bench_results(root, kept)
    assert found == [only_run, kept / "a.json", kept / "b.json"]


def test_each_image_vae_try_goes_on_from_a_bundled_model_or_an_earlier_kept_export(
    board_script, monkeypatch
):
    """A fresh clone continues the tries' chain: each starts from a bundled image VAE or an
    earlier try's export in results/board/encoders (kept there), never a runs/ folder."""
    from lidar_nav_envs import pretrained

    earlier: list[str] = []
    for run in board_script.IMAGE_VAE_RUNS_OF_BOARD:
        kept = [str(board_script.ENCODERS / name) for name in earlier]
        assert run.init_from in pretrained.list_models() or run.init_from in kept, run.name
        earlier.append(run.name)
    recorded = json.loads((ROOT / "results" / "board" / "agents.json").read_text())
    on_board = {row["encoder"] for row in json.loads(PACKAGED_BOARD.read_text())["encoders"]}
    assert on_board <= set(recorded) and board_script.CONTROL in recorded
    # the ClutteredRoom board: its control first, at least 16 members beside it, and the page's
    # tables as its committed results have them
    cluttered = list(board_script.CLUTTERED_MEMBERS)
    assert cluttered[0] == board_script.CLUTTERED_CONTROL and len(cluttered) >= 17
    monkeypatch.chdir(ROOT)
    tables = ROOT / "results" / "board" / "cluttered" / "results.md"
    assert tables.read_text() == board_script.cluttered_tables()
