"""``lidar-nav evaluate`` and what it reports: Wilson intervals of the rates (against textbook
values), the bootstrap interval of the mean targets, a trained agent on its own env and on
another (transfer) beside the reference agents on the same episodes, the JSON record, and a
one-line error (exit 2) for every bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from agents_for_tests import run_cli as run

from lidar_nav_envs import seeds
from lidar_nav_envs.episodes import Episode, Evaluation, evaluation_table
from lidar_nav_envs.intervals import bootstrap_mean_interval, normal_quantile, wilson_interval

# Newcombe (1998), "Two-sided confidence intervals for the single proportion: comparison of
# seven methods", Statistics in Medicine 17, Table II, method 3 (Wilson score, no continuity
# correction), 95 %.
NEWCOMBE_WILSON = [
    (81, 263, 0.2553, 0.3662),
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0000, 0.1611),
    (1, 29, 0.0061, 0.1718),
]


@pytest.mark.parametrize(("successes", "trials", "low", "high"), NEWCOMBE_WILSON)
def test_wilson_interval_gives_the_textbook_values(successes, trials, low, high):
    got = wilson_interval(successes, trials)
    assert got == pytest.approx((low, high), abs=5e-5)


def test_wilson_interval_agrees_with_scipy():
    stats = pytest.importorskip("scipy.stats")
    for trials in (1, 7, 20, 100):
        for successes in range(trials + 1):
            ci = stats.binomtest(successes, trials).proportion_ci(0.95, method="wilson")
            assert wilson_interval(successes, trials) == pytest.approx((ci.low, ci.high), abs=1e-9)


def test_wilson_interval_ends_and_bad_inputs():
    assert normal_quantile(0.95) == pytest.approx(1.959964, abs=1e-6)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0
    narrow, wide = wilson_interval(5, 10, confidence=0.5), wilson_interval(5, 10, confidence=0.99)
    assert wide[0] < narrow[0] < 0.5 < narrow[1] < wide[1]
    for bad in [(3, 2), (-1, 2), (1, -2), (0.5, 2)]:
        with pytest.raises(ValueError):
            wilson_interval(*bad)
    with pytest.raises(ValueError, match="confidence"):
        wilson_interval(1, 2, confidence=1.0)


def test_the_bootstrap_interval_is_seeded_and_brackets_the_mean():
    values = [1, 1, 2, 3, 5, 8, 13, 20, 20, 20]
    a = bootstrap_mean_interval(values, np.random.default_rng(3))
    assert a == bootstrap_mean_interval(values, np.random.default_rng(3))
    assert a[0] < np.mean(values) < a[1]
    assert bootstrap_mean_interval([4, 4, 4], np.random.default_rng(0)) == (4.0, 4.0)
    assert all(math.isnan(v) for v in bootstrap_mean_interval([], np.random.default_rng(0)))


def test_an_evaluation_reports_its_rates_and_targets_with_intervals():
    played = [
        Episode(seed=7 + i, reward=r, outcome=o, targets=t)
        for i, (r, o, t) in enumerate(
            [(1.0, "reached", 3), (-1.0, "collision", 2), (0.0, "timeout", 20), (1.0, "reached", 5)]
        )
    ]
    ev = Evaluation.of(played, agent="a", max_targets=20)
    figures = ev.summary()
    assert (figures["success_rate"], figures["collision_rate"], figures["timeout_rate"]) == (
        0.5,
        0.25,
        0.25,
    )
    assert figures["success_interval"] == pytest.approx(list(wilson_interval(2, 4)))
    assert figures["timeout_interval"] == pytest.approx(list(wilson_interval(1, 4)))
    assert figures["mean_targets"] == 7.5
    rng = seeds.stream(7, seeds.EVALUATION_BOOTSTRAP)
    assert figures["targets_interval"] == list(bootstrap_mean_interval([3, 2, 20, 5], rng))
    assert figures["outcomes"] == ["reached", "collision", "timeout", "reached"]
    table = evaluation_table([ev])
    assert "| a | 4 | 0.50 [0.15, 0.85] |" in table and "Wilson" in table
    json.dumps(figures)  # JSON-ready


def test_a_reference_agent_is_scored_beside_the_others(tmp_path, capsys):
    out = tmp_path / "eval.json"
    code, printed, err = run(
        capsys, "evaluate", "--agent", "pole-blind", "--episodes", "4", "--seed", "3",
        "--out", str(out),
    )  # fmt: skip
    assert code == 0, err
    assert printed.count("| pole-blind | 4 |") == 1 and "| scripted-oracle | 4 |" in printed
    record = json.loads(out.read_text())
    assert record["command"].startswith("lidar-nav evaluate --agent pole-blind")
    assert (record["env_id"], record["backend"], record["seed"]) == ("SimpleRoom-v0", "analytic", 3)
    assert set(record["references"]) == {"random", "pole-blind", "scripted-oracle"}
    # the agent and the reference of the same name play the very same episodes
    assert record["evaluation"] == record["references"]["pole-blind"]
    assert record["intervals"]["rates"] == "Wilson score interval"


def test_a_trained_agent_on_its_own_env_and_on_another(tiny_agent_run, tmp_path, capsys):
    own, other = tmp_path / "own.json", tmp_path / "cluttered.json"
    args = ["evaluate", "--agent", str(tiny_agent_run), "--episodes", "3", "--num-envs", "2"]
    code, printed, err = run(capsys, *args, "--out", str(own))
    assert code == 0, err
    assert "SimpleRoom-v0 (analytic)" in printed and "(latent, range-vae-simple-k16)" in printed
    code, printed, err = run(capsys, *args, "--env", "ClutteredRoom-v0", "--out", str(other))
    assert code == 0, err
    for path, env_id in ((own, "SimpleRoom-v0"), (other, "ClutteredRoom-v0")):
        record = json.loads(path.read_text())
        assert record["env_id"] == env_id and record["episodes"] == 3
        figures = record["evaluation"]
        assert len(figures["outcomes"]) == 3
        rates = [figures[f"{r}_rate"] for r in ("success", "collision", "timeout")]
        assert sum(rates) == pytest.approx(1.0)
        low, high = figures["targets_interval"]
        assert 1 <= low <= figures["mean_targets"] <= high <= figures["max_targets"]
    # the same seeds give the same reference episodes as a reference agent's own evaluation
    alone = ["--agent", "random", "--episodes", "3", "--env", "ClutteredRoom-v0"]
    code, _, _ = run(capsys, "evaluate", *alone, "--out", str(tmp_path / "random.json"))
    random = json.loads((tmp_path / "random.json").read_text())["evaluation"]
    assert json.loads(other.read_text())["references"]["random"] == random


BAD_INPUTS = {
    "unknown agent": ["--agent", "no-such-agent"],
    "not json": ["--agent", "random", "--episodes", "1", "--out", "{tmp}/eval.txt"],
    "backend of a replay": ["--agent", "random", "--env", "RealScanReplay-v0", "--backend",
                            "pybullet", "--episodes", "1"],
    "unknown env": ["--agent", "random", "--env", "NoSuchRoom-v0"],
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_inputs_are_one_line_and_exit_2(case, tmp_path, capsys):
    argv = [word.format(tmp=tmp_path) for word in BAD_INPUTS[case]]
    code, _, err = run(capsys, "evaluate", *argv)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("lidar-nav evaluate: error: "), err


def test_an_env_the_observation_does_not_fit_is_one_line_and_exit_2(tiny_agent_run, capsys):
    # the agent's range VAE reads SimpleRoom's scans; the recording has other beams and a goal
    code, _, err = run(
        capsys, "evaluate", "--agent", str(tiny_agent_run), "--env", "RealScanReplay-v0",
        "--episodes", "1",
    )  # fmt: skip
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "does not fit RealScanReplay-v0" in lines[0], err
