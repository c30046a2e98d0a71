"""The agent probes (expert action, reward, collision) on the oracle's probe set, and
bench-encoders' use."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from lidar_nav_envs import seeds
from lidar_nav_envs.cli import encoders as cli_encoders
from lidar_nav_envs.cli import main
from lidar_nav_envs.datasets import collect, preset
from lidar_nav_envs.encoder_eval import BenchmarkError, bench_encoders
from lidar_nav_envs.encoder_eval import agent_probes as probes
from lidar_nav_envs.encoder_eval.agent_probes import (
    HEADLINE_KEYS,
    episode_folds,
    probe_latents,
    reference_features,
)
from lidar_nav_envs.encoder_eval.probe_set import (
    ARRAYS,
    DEFAULT_EPISODES,
    PROBE_SET_FILE,
    ProbeSetConfig,
    build_probe_set,
    load_probe_set,
    probe_set_for,
)
from lidar_nav_envs.encoder_eval.report import CSV_COLUMNS

ENCODER = "test_encoder_eval:NearestRangeEncoder"
"""A range encoder without torch: latent = (nearest valid range, mean range)."""

ROW_KEYS = (*HEADLINE_KEYS, "probe_cpu_seconds", "agent_probes", "bench_cpu_seconds")

SMALL = ProbeSetConfig(episodes=60, candidates=8)
"""About 110 SimpleRoom states: enough to tell a pole from no pole, built in a fraction of a s."""


@pytest.fixture(scope="module")
def probe_set():
    return build_probe_set(SMALL)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """4 rooms x 2 trajectories x 4 steps of SimpleRoom: 16 train, 8 validation, 8 test scans."""
    folder = tmp_path_factory.mktemp("agent-probes") / "tiny"
    collect(preset("simple", rooms=4, trajectories_per_room=2, max_steps=4), folder)
    return folder


def noise(probe_set, k=4, seed=0):
    return np.random.default_rng(seed).normal(size=(probe_set.states, k))


# -- the probe set -----------------------------------------------------------------------------


def test_probe_set_holds_the_oracles_states_with_both_outcomes(probe_set):
    n = probe_set.states
    assert n > SMALL.episodes  # the oracle takes one or more steps an episode
    assert probe_set.scans.shape == (n, probe_set.lidar.num_beams)
    assert probe_set.candidates.shape == (n, SMALL.candidates, 2)
    assert 0.05 < probe_set.reaches.mean() < 0.6  # both outcomes occur
    assert 0.02 < probe_set.collides.mean() < 0.5  # some paths hit a wall first
    assert not (probe_set.reaches & probe_set.collides).any()  # the first event decides
    assert set(np.unique(probe_set.episode)) == set(range(SMALL.episodes))
    limit = 2.0  # the action box (TaskConfig.action_limit)
    assert np.abs(probe_set.candidates).max() <= limit and np.abs(probe_set.actions).max() <= limit
    assert probe_set.record["success_rate"] > 0.9


def test_probe_set_is_deterministic_for_a_seed_and_differs_across_seeds(probe_set):
    again = build_probe_set(SMALL)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(again, name), getattr(probe_set, name), name)
    other = build_probe_set(ProbeSetConfig(episodes=SMALL.episodes, candidates=8, seed=1))
    assert not np.array_equal(other.episode_seed, probe_set.episode_seed)


def test_probe_set_file_is_reused_and_another_configuration_refused(probe_set, tmp_path):
    built = probe_set_for(tmp_path, ProbeSetConfig(episodes=8, candidates=4))
    stamp = (tmp_path / PROBE_SET_FILE).stat().st_mtime_ns
    kept = probe_set_for(tmp_path, ProbeSetConfig(episodes=8, candidates=4))
    assert (tmp_path / PROBE_SET_FILE).stat().st_mtime_ns == stamp
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(kept, name), getattr(built, name), name)
    assert kept.config == built.config
    with pytest.raises(BenchmarkError, match=r"another configuration: episodes 8 \(asked 9\)"):
        probe_set_for(tmp_path, ProbeSetConfig(episodes=9, candidates=4))


def test_probe_set_of_an_older_format_is_built_again(tmp_path):
    config = ProbeSetConfig(episodes=8, candidates=4)
    built = probe_set_for(tmp_path, config)
    path = tmp_path / PROBE_SET_FILE
    with np.load(path) as data:
        header = json.loads(str(data["header"]))
        arrays = {name: data[name] for name in ARRAYS if name != "collides"}
    header["identity"]["format"] = 1  # as written before the collision probe
    np.savez(path, header=np.array(json.dumps(header)), **arrays)
    with pytest.raises(BenchmarkError, match="is not a readable probe set"):
        load_probe_set(path)
    again = probe_set_for(tmp_path, config)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(again, name), getattr(built, name), name)
    assert load_probe_set(path).config == config  # written in the current format


# -- the probes --------------------------------------------------------------------------------


def test_probes_tell_a_latent_that_holds_the_pole_from_one_that_does_not(probe_set):
    references = reference_features(probe_set)
    pole = probe_latents(references["pole-position"], probe_set, seed=0).headline()
    blind = probe_latents(references["pole-blind"], probe_set, seed=0).headline()
    random = probe_latents(noise(probe_set), probe_set, seed=0).headline()
    for other in (blind, random):
        assert pole["expert_action_r2_ridge"] > other["expert_action_r2_ridge"] + 0.3
        assert pole["expert_action_r2_mlp"] > other["expert_action_r2_mlp"] + 0.3
        assert pole["reward_auc_linear"] > other["reward_auc_linear"] + 0.1
        assert pole["reward_auc_mlp"] > other["reward_auc_mlp"] + 0.1
    assert pole["expert_action_r2_ridge"] > 0.7 and pole["reward_auc_linear"] > 0.85
    assert random["expert_action_r2_ridge"] < 0.2


def test_collision_probe_reads_the_walls(probe_set):
    """A few of the scan's ranges tell which targets run into a wall; noise does not."""
    walls = np.minimum(probe_set.scans[:, ::60], 10.0).astype(np.float64)
    seen = probe_latents(walls, probe_set, seed=0).headline()
    random = probe_latents(noise(probe_set), probe_set, seed=0).headline()
    assert seen["collision_auc_linear"] > random["collision_auc_linear"] + 0.2
    assert seen["collision_auc_mlp"] > random["collision_auc_mlp"] + 0.1
    assert random["collision_auc_linear"] < 0.65


def test_goal_observed_expert_probe_reads_what_the_scan_adds_to_the_goal():
    """In ClutteredRoom-v0 the oracle's detours round the obstacles are in the scan, not in the
    goal: a few of the scan's ranges add to the goal, noise only costs the MLP (it overfits);
    the goal-alone figure is the same whatever the latent."""
    cluttered = build_probe_set(
        ProbeSetConfig(env_id="ClutteredRoom-v0", episodes=300, candidates=2)
    )
    walls = np.minimum(cluttered.scans[:, ::30], 10.0).astype(np.float64)
    seen = probes.goal_observed_expert_probe(walls, cluttered, seed=0)
    blind = probes.goal_observed_expert_probe(noise(cluttered), cluttered, seed=0)
    assert seen.r2_goal_alone_mlp == blind.r2_goal_alone_mlp
    assert 0.2 < seen.r2_goal_alone_mlp < 0.9  # the goal tells much of the move, not all
    assert seen.gain_mlp > blind.gain_mlp + 0.05
    assert blind.gain_mlp < 0.02
    assert seen.gain_mlp == pytest.approx(seen.r2_mlp - seen.r2_goal_alone_mlp)


def test_probes_are_deterministic_for_a_seed(probe_set):
    z = noise(probe_set) + reference_features(probe_set)["pole-position"][:, :1]
    first, again = (probe_latents(z, probe_set, seed=3) for _ in range(2))
    assert first.headline() == again.headline()
    assert first.expert_action.mlp_epochs == again.expert_action.mlp_epochs
    other = probe_latents(z, probe_set, seed=4).headline()
    assert other != first.headline()  # another split and other MLP weights


def test_held_out_episodes_are_never_fitted(probe_set, monkeypatch):
    """Every row any learner sees (fits, cross-validation, early stopping) is of a fit episode."""
    folds = episode_folds(probe_set.episode, seed=0)
    held = set(probe_set.episode[folds < 0])
    fitted = set(probe_set.episode[folds >= 0])
    assert held and fitted and not held & fitted
    assert abs(len(held) - SMALL.episodes / 2) <= 1
    # the latent's first coordinate is the state's index: a row tells whose state it is
    index = np.arange(probe_set.states, dtype=np.float64)
    z = np.column_stack([index, noise(probe_set, k=2)])
    seen: list[np.ndarray] = []

    def spy(function, *columns):
        def wrapped(*args, **kwargs):
            for position in columns:
                seen.append(np.asarray(args[position])[:, 0])
            if "validation" in function.__code__.co_varnames[:3]:
                seen.append(np.asarray(args[2][0])[:, 0])
            return function(*args, **kwargs)

        return wrapped

    monkeypatch.setattr(probes, "fit_ridge", spy(probes.fit_ridge, 0))
    monkeypatch.setattr(probes, "ridge_cv", spy(probes.ridge_cv, 0))
    monkeypatch.setattr(probes, "fit_mlp", spy(probes.fit_mlp, 0))
    probes.expert_action_probe(z, probe_set, seed=0)
    states = np.concatenate(seen).astype(np.int64)
    assert len(states) and set(probe_set.episode[states]) <= fitted
    # the reward probe standardises the latent: its rows are told apart by the raw index
    seen.clear()
    standardised = probes.standardiser(index[folds >= 0, None])(index[:, None])[:, 0]
    monkeypatch.setattr(probes, "fit_logistic", spy(probes.fit_logistic, 0))
    monkeypatch.setattr(probes, "logistic_cv", spy(probes.logistic_cv, 0))
    probes.reward_probe(z, probe_set, seed=0)
    rows = np.concatenate(seen)
    states = np.rint(np.interp(rows, standardised, index)).astype(np.int64)
    assert len(states) and set(probe_set.episode[states]) <= fitted


def test_bad_inputs_give_one_line_errors(probe_set, tmp_path):
    cases = [
        (ValueError, r"env_id must be one of", dict(env_id="RealScanReplay-v0")),
        (ValueError, r"episodes must be in \[4,", dict(episodes=2)),
        (TypeError, r"lidar must be a LidarConfig", dict(lidar={"num_beams": 10})),
        (TypeError, r"unexpected keyword argument 'episode'", dict(episode=5)),
    ]
    for error, message, kwargs in cases:
        with pytest.raises(error, match=message) as caught:
            ProbeSetConfig(**kwargs)
        assert "\n" not in str(caught.value)
    with pytest.raises(ValueError, match=r"one row per probe state \(\d+\), got shape \(3, 2\)"):
        probe_latents(np.zeros((3, 2)), probe_set, seed=0)
    bad = np.zeros((probe_set.states, 2))
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="must be finite"):
        probe_latents(bad, probe_set, seed=0)
    (tmp_path / PROBE_SET_FILE).write_bytes(b"not a zip file")
    with pytest.raises(BenchmarkError, match=r"is not a readable probe set .*delete it") as caught:
        load_probe_set(tmp_path / PROBE_SET_FILE)
    assert "\n" not in str(caught.value)


# -- in bench-encoders -------------------------------------------------------------------------


def bench_cli(*arguments: str) -> int:
    """``lidar-nav bench-encoders``; a user error (exit 2) raised as ``SystemExit(line)``."""
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr):
        code = main(["bench-encoders", *arguments])
    if code == 2:
        raise SystemExit(stderr.getvalue().strip())
    return code


def test_bench_encoders_cli_writes_the_agent_probes_and_reuses_the_probe_set(tiny, tmp_path):
    out = tmp_path / "bench"
    spec = ENCODER
    arguments = ["--dataset", str(tiny), "--encoders", spec, "--out", str(out)]
    assert bench_cli(*arguments, "--probe-episodes", "8") == 0
    results = json.loads((out / "results.json").read_text())
    (row,) = results["encoders"]
    assert set(ROW_KEYS) <= set(row)
    for key in HEADLINE_KEYS:
        assert isinstance(row[key], float), key
    assert 0 < row["probe_cpu_seconds"] <= row["bench_cpu_seconds"]
    assert row["agent_probes"]["expert_action"]["test_states"] > 0
    entry = results["agent_probes"]
    assert entry["probe_set"]["config"]["episodes"] == 8 and entry["reused"] is False
    assert entry["held_out_episodes"] + entry["fit_episodes"] == 8
    assert set(entry["references"]) == {"pole-position", "pole-blind"}
    assert entry["seed_streams"]["AGENT_PROBE_SPLIT"] == seeds.AGENT_PROBE_SPLIT
    with (out / "results.csv").open() as handle:
        (line,) = csv.DictReader(handle)
    assert tuple(line) == CSV_COLUMNS
    assert float(line["reward_auc_mlp"]) == pytest.approx(row["reward_auc_mlp"])
    assert float(line["bench_cpu_seconds"]) == pytest.approx(row["bench_cpu_seconds"])
    markdown = (out / "results.md").read_text()
    assert "reward AUC linear" in markdown and "## The agent probes" in markdown
    # a second run reuses the probe set and gives the same figures
    assert bench_cli(*arguments, "--probe-episodes", "8") == 0
    again = json.loads((out / "results.json").read_text())
    assert again["agent_probes"]["reused"] is True
    assert {k: again["encoders"][0][k] for k in HEADLINE_KEYS} == {k: row[k] for k in HEADLINE_KEYS}
    # another probe set into the same folder is refused in one line
    with pytest.raises(
        SystemExit, match=r"^lidar-nav bench-encoders: error: .*another configuration"
    ):
        bench_cli(*arguments, "--probe-episodes", "9")


def test_no_agent_probes_leaves_their_entries_empty(tiny, tmp_path):
    out = tmp_path / "bench"
    spec = ENCODER
    assert bench_cli("--dataset", str(tiny), "--encoders", spec, "--out", str(out),
                     "--no-agent-probes") == 0  # fmt: skip
    results = json.loads((out / "results.json").read_text())
    (row,) = results["encoders"]
    assert {key: row[key] for key in ROW_KEYS[:-1]} == dict.fromkeys(ROW_KEYS[:-1])
    assert row["bench_cpu_seconds"] > 0
    assert results["agent_probes"] is None and not (out / PROBE_SET_FILE).exists()


def test_bench_refuses_bad_agent_probe_arguments(tiny, tmp_path):
    with pytest.raises(ValueError, match=r"probe_episodes must be in \[4,"):
        bench_encoders(tiny, [ENCODER], tmp_path, probe_episodes=2, progress=False)
    with pytest.raises(TypeError, match="agent_probes must be a bool"):
        bench_encoders(tiny, [ENCODER], tmp_path, agent_probes="no", progress=False)
    with pytest.raises(SystemExit, match=r"^lidar-nav bench-encoders: error: .*probe_episodes"):
        bench_cli("--dataset", str(tiny), "--encoders", ENCODER,
                  "--out", str(tmp_path), "--probe-episodes", "3")  # fmt: skip


def test_the_clis_default_probe_set_is_the_librarys():
    assert cli_encoders.PROBE_EPISODES == DEFAULT_EPISODES


# -- the committed measurement -----------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[1]
MEASURED = ROOT / "results" / "encoders" / "simple-agent-probes" / "results.json"


def test_the_committed_range_encoders_cost_at_most_five_cpu_minutes_and_the_docs_say_theirs():
    if not MEASURED.exists():
        pytest.skip(f"no committed measurement in {MEASURED.parent}")
    results = json.loads(MEASURED.read_text())
    assert results["dataset"]["max_scans"] is None  # every scan of the collection
    rows = {row["name"]: row for row in results["encoders"]}
    for row in rows.values():
        assert row["input_kind"] == "ranges" and 0 < row["bench_cpu_seconds"] <= 300
    prose = " ".join((ROOT / "docs" / "benchmarking.md").read_text().split())
    pole, plain = rows["range-vae-simple-k16-small-objects-x20"], rows["range-vae-simple-k16"]
    said = (
        "The {:.2f} / {:.2f} expert R² and {:.2f} / {:.2f} reward AUC of the x20 range VAE, "
        "against {:.2f} / {:.2f} and {:.2f} / {:.2f} of the paper-ELBO one"
    ).format(*(row[key] for row in (pole, plain) for key in HEADLINE_KEYS[:4]))
    assert said in prose
    image = json.loads(
        (MEASURED.parents[1] / "simple-agent-probes-image" / "results.json").read_text()
    )
    (row,) = image["encoders"]
    assert (
        f"`{row['name']}` with `--max-scans {image['dataset']['max_scans']}` took "
        f"{row['bench_cpu_seconds']:.0f} CPU-seconds, its agent probes "
        f"{row['probe_cpu_seconds']:.0f} of them"
    ) in prose
