"""The encoder benchmark (encoder_eval): FP/FN/MSE, Welch's t-test, probes, RL columns, CLI."""

from __future__ import annotations

import ast
import contextlib
import csv
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import lidar_nav_envs.encoder_eval as encoder_eval
from lidar_nav_envs import seeds
from lidar_nav_envs.cli import main
from lidar_nav_envs.datasets import DatasetError, collect, load_split, preset
from lidar_nav_envs.encoder_eval import (
    PROBE_TARGETS,
    BenchmarkError,
    EncoderError,
    ProbeTarget,
    bench_encoders,
    fit_ridge,
    linear_probe,
    nearest_obstacle_distance,
    read_rl_experiment,
    reconstruction_errors,
    reconstruction_metrics,
    results_csv,
    results_markdown,
    welch_t_test,
)
from lidar_nav_envs.encoder_eval.probes import probe_latents, probe_targets
from lidar_nav_envs.encoder_eval.splits import subset
from lidar_nav_envs.models import ImageVAE, RangeVAE
from lidar_nav_envs.preprocessing import OccupancyImageConfig, occupancy_images

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """One intra-op thread: the models are small and a VAE job may share the CPU."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """4 rooms x 2 trajectories x 4 steps: 16 train, 8 validation, 8 test scans."""
    folder = tmp_path_factory.mktemp("bench") / "tiny"
    collect(preset("simple", rooms=4, trajectories_per_room=2, max_steps=4), folder)
    return folder


@pytest.fixture(scope="module")
def no_test_split(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bench") / "no-test"
    config = preset(
        "simple", rooms=2, trajectories_per_room=1, max_steps=2, split_fractions=(0.5, 0.5, 0.0)
    )
    collect(config, folder)
    return folder


# -- encoders for the module:attribute form (importable as test_encoder_eval:...) --------------


def tiny_range_vae():
    """An untrained raw-range VAE of the bundled architecture (k = 4, 1080 beams)."""
    torch.manual_seed(1)
    return RangeVAE(latent_dim=4, num_beams=1080)


def tiny_image_vae():
    """An untrained image VAE of the bundled architecture at 64 x 64 pixels (fast)."""
    torch.manual_seed(2)
    return ImageVAE(latent_dim=4, image_config=OccupancyImageConfig(size=64))


def range_vae_360():
    return RangeVAE(latent_dim=4, num_beams=360)


class PerfectImageEncoder:
    """Reconstructs its input exactly: every reconstruction metric must be 0."""

    input_kind = "image"
    latent_dim = 2

    def encode(self, inputs):
        images = np.asarray(inputs, dtype=np.float32)
        mean = np.stack([images.mean(axis=(1, 2)), images[:, :160].mean(axis=(1, 2))], axis=1)
        return mean, np.zeros_like(mean)

    def reconstruct(self, inputs, rng):
        return np.array(inputs, dtype=bool), np.asarray(inputs, dtype=np.float32)


class NearestRangeEncoder:
    """Latent = (nearest valid range, mean range): the obstacle probe must be near perfect."""

    input_kind = "ranges"
    latent_dim = 2

    def encode(self, inputs):
        r = np.asarray(inputs, dtype=np.float32)
        nearest = np.where(r > 0, r, np.inf).min(axis=1)
        mean = np.stack([nearest, r.mean(axis=1)], axis=1).astype(np.float32)
        return mean, np.zeros_like(mean)


class WrongShapeEncoder(PerfectImageEncoder):
    def reconstruct(self, inputs, rng):
        images = np.asarray(inputs, dtype=bool)[:, :10]
        return images, images.astype(np.float32)


# -- FP / FN / MSE on hand-made images -------------------------------------------------------------


def hand_made_truth():
    truth = np.zeros((2, 320, 320), dtype=bool)
    truth[0, 100, 50:80] = True  # 30 occupied pixels
    truth[1, 10:20, 10] = True  # 10
    truth[1, 300, 300] = True  # 11
    return truth


def test_exact_reconstruction_has_no_errors():
    truth = hand_made_truth()
    errors = reconstruction_errors(truth, truth.copy(), truth.astype(np.float32))
    for name in ("fp", "fn", "mse"):
        np.testing.assert_array_equal(errors[name], [0.0, 0.0])


def test_all_free_reconstruction_misses_every_occupied_pixel():
    truth = hand_made_truth()
    free = np.zeros_like(truth)
    errors = reconstruction_errors(truth, free, free.astype(np.float32))
    np.testing.assert_array_equal(errors["fn"], [30, 11])
    np.testing.assert_array_equal(errors["fp"], [0, 0])
    np.testing.assert_array_equal(errors["mse"], [30, 11])  # a SUM over pixels, not a mean


def test_half_probability_expectation_gives_a_quarter_per_pixel():
    truth = hand_made_truth()
    half = np.full(truth.shape, 0.5, dtype=np.float32)
    errors = reconstruction_errors(truth, truth, half)
    np.testing.assert_allclose(errors["mse"], [0.25 * 320 * 320] * 2, rtol=1e-12)


def test_mixed_reconstruction_counts_false_positives_and_negatives():
    truth = np.zeros((4, 4), dtype=bool)
    truth[0, :3] = True
    sample = np.zeros((4, 4), dtype=np.uint8)
    sample[0, :2] = 1  # 2 of 3 found: FN 1
    sample[3, :] = 1  # 4 extra: FP 4
    expected = np.where(truth, 0.9, 0.2).astype(np.float32)
    errors = reconstruction_errors(truth, sample, expected)
    assert errors["fp"].tolist() == [4.0]
    assert errors["fn"].tolist() == [1.0]
    np.testing.assert_allclose(errors["mse"], [3 * 0.1**2 + 13 * 0.2**2], rtol=1e-6)


def test_reconstruction_errors_reject_bad_inputs():
    truth = np.zeros((1, 4, 4), dtype=bool)
    with pytest.raises(ValueError, match="share one shape"):
        reconstruction_errors(truth, np.zeros((1, 4, 5), bool), np.zeros((1, 4, 4)))
    with pytest.raises(ValueError, match="binary"):
        reconstruction_errors(truth, np.full((1, 4, 4), 0.5), np.zeros((1, 4, 4)))
    with pytest.raises(ValueError, match="finite"):
        reconstruction_errors(truth, truth, np.full((1, 4, 4), np.nan))


# -- Welch's t-test ------------------------------------------------------------------------------


WELCH_SAMPLES = [
    ([1.0, 2.0, 3.5], [2.0, 5.0, 7.0, 9.1]),
    (np.random.default_rng(0).normal(0, 1, 40), np.random.default_rng(1).normal(0.4, 3, 11)),
    (np.random.default_rng(2).normal(240, 35, 300), np.random.default_rng(3).normal(266, 80, 57)),
    (np.random.default_rng(4).normal(0, 1, 500), np.random.default_rng(5).normal(0.6, 2, 800)),
    (np.random.default_rng(6).normal(5, 0.1, 7), np.random.default_rng(7).normal(5, 40, 1000)),
]


@pytest.mark.parametrize("a, b", WELCH_SAMPLES)
def test_welch_t_test_matches_scipy(a, b):
    stats = pytest.importorskip("scipy.stats")
    expected = stats.ttest_ind(a, b, equal_var=False)
    result = welch_t_test(a, b)
    assert result.t == pytest.approx(float(expected.statistic), rel=1e-10)
    assert result.df == pytest.approx(float(expected.df), rel=1e-10)
    assert result.p == pytest.approx(float(expected.pvalue), rel=1e-8)
    assert (result.n_a, result.n_b) == (len(a), len(b))


def test_welch_t_test_keeps_relative_precision_of_tiny_p_values():
    a = np.random.default_rng(8).normal(0, 1, 200)
    b = np.random.default_rng(9).normal(1.5, 1, 150)
    result = welch_t_test(a, b)
    assert 0 < result.p < 1e-30
    stats = pytest.importorskip("scipy.stats")
    assert result.p == pytest.approx(float(stats.ttest_ind(a, b, equal_var=False).pvalue), rel=1e-8)


def test_welch_t_test_degenerate_samples():
    assert math.isnan(welch_t_test([1.0], [1.0, 2.0]).p)
    same = welch_t_test([3.0, 3.0, 3.0], [3.0, 3.0])
    assert math.isnan(same.t) and math.isnan(same.p)
    apart = welch_t_test([3.0, 3.0, 3.0], [4.0, 4.0])
    assert apart.t == -math.inf and apart.p == 0.0


def test_welch_t_test_without_scipy_says_how_to_install_it(monkeypatch, tiny, tmp_path):
    monkeypatch.setitem(sys.modules, "scipy", None)
    monkeypatch.setitem(sys.modules, "scipy.stats", None)
    with pytest.raises(BenchmarkError, match=r"needs scipy.*pip install scipy"):
        welch_t_test([1.0, 2.0, 3.0], [2.0, 4.0, 7.0])
    # Without scipy only one encoder can be benchmarked; two fail before any work is done.
    out = tmp_path / "out"
    with pytest.raises(SystemExit, match=r"^bench-encoders: error: Welch's t-test needs scipy"):
        cli(
            str(tiny), "test_encoder_eval:PerfectImageEncoder,test_encoder_eval:tiny_range_vae", out
        )
    assert not out.exists()


# -- linear probes -------------------------------------------------------------------------------


def synthetic_pole(n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-5.0, 5.0, size=(n, 2))


def test_probe_recovers_a_linearly_encoded_pole_position():
    mixing = np.array([[0.8, -0.3, 2.0, 0.0], [0.1, 1.5, -1.0, 0.0]])
    splits = {}
    for name, n, seed in (("train", 600, 0), ("validation", 200, 1), ("test", 400, 2)):
        pole = synthetic_pole(n, seed)
        rng = np.random.default_rng(seed + 10)
        latent = pole @ mixing + 3.0 + 0.01 * rng.standard_normal((n, 4))
        latent[:, 3] = rng.standard_normal(n)  # a nuisance dimension
        splits[name] = (latent, pole)
    result = linear_probe(*splits["train"], *splits["test"], validation=splits["validation"])
    assert result.r2 > 0.99
    assert all(r2 > 0.99 for r2 in result.r2_per_output)
    assert result.rmse < 0.05
    assert result.lambda_source == "validation"
    assert (result.n_train, result.n_test) == (600, 400)


def test_probe_scores_about_zero_on_noise_latents():
    splits = {}
    for name, n, seed in (("train", 1000, 3), ("validation", 300, 4), ("test", 1000, 5)):
        splits[name] = (
            np.random.default_rng(seed + 20).standard_normal((n, 4)),
            synthetic_pole(n, seed),
        )
    result = linear_probe(*splits["train"], *splits["test"], validation=splits["validation"])
    assert abs(result.r2) < 0.03
    # Predicting the mean of a uniform(-5, 5)^2 target: RMSE ~ sqrt(2 * 100 / 12) = 4.08 m.
    assert result.rmse == pytest.approx(math.sqrt(200 / 12), rel=0.05)


def test_probe_without_validation_uses_the_fixed_lambda_and_skips_nan_targets():
    x = np.random.default_rng(0).standard_normal((50, 3))
    y = x @ np.array([1.0, -2.0, 0.5])
    y[:5] = np.nan
    result = linear_probe(x, y, x, y)
    assert result.lambda_source == "fixed" and result.ridge_lambda == 1e-2
    assert result.n_train == result.n_test == 45
    assert result.r2 > 0.999


def test_ridge_without_penalty_is_least_squares():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((30, 3)) * [1.0, 10.0, 0.1] + [5.0, -2.0, 0.0]
    y = x @ np.array([[1.0, 0.5], [-2.0, 0.0], [0.3, 4.0]]) + [0.7, -1.0]
    model = fit_ridge(x, y, 0.0)
    np.testing.assert_allclose(model.predict(x), y, atol=1e-9)
    shrunk = fit_ridge(x, y, 100.0)
    assert np.abs(shrunk.weights).sum() < 0.1 * np.abs(model.weights).sum()


def test_nearest_obstacle_is_the_smallest_valid_range():
    ranges = np.array([[0.0, 3.0, 1.5, 0.0], [0.0, 0.0, 0.0, 0.0], [12.0, 9.0, np.nan, np.inf]])
    distance = nearest_obstacle_distance(ranges, max_range=10.0)
    assert distance[0] == 1.5
    assert math.isnan(distance[1])
    assert distance[2] == 9.0


# -- reconstruction through the bundled architectures --------------------------------------------


def test_range_vae_metrics_decode_the_posterior_mean(tiny):
    test = load_split(tiny, "test")
    model = tiny_range_vae()
    result = reconstruction_metrics(model, test, batch_size=64, seed=5, keep=[0, 3])
    lidar = test.lidar_config()
    truth = occupancy_images(test.ranges, lidar)
    with torch.inference_mode():
        mean, _ = model.eval().encode(torch.from_numpy(test.ranges))
        expected = occupancy_images(model.reconstruct_ranges(mean).numpy(), lidar)
        generator = torch.Generator().manual_seed(5)
        drawn = model.reconstruct_ranges(mean, sample=True, generator=generator).numpy()
    sample = occupancy_images(drawn, lidar)
    np.testing.assert_allclose(result.latents, mean.numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(result.errors["mse"], (expected ^ truth).sum(axis=(1, 2)))
    np.testing.assert_array_equal(result.errors["fp"], (sample & ~truth).sum(axis=(1, 2)))
    np.testing.assert_array_equal(result.errors["fn"], (~sample & truth).sum(axis=(1, 2)))
    assert result.errors["fp"].sum() > 0
    assert sorted(result.kept) == [0, 3]
    np.testing.assert_array_equal(result.kept[3][0], truth[3])
    np.testing.assert_array_equal(result.kept[3][1], sample[3])
    again = reconstruction_metrics(model, test, batch_size=3, seed=5)
    np.testing.assert_array_equal(again.errors["mse"], result.errors["mse"])


def test_image_vae_metrics_use_pixel_probabilities(tiny):
    test = load_split(tiny, "test")
    model = ImageVAE(latent_dim=4).eval()  # the paper's 320 x 320 image
    result = reconstruction_metrics(model, test, batch_size=4, seed=0)
    truth = occupancy_images(test.ranges, test.lidar_config())
    with torch.inference_mode():
        mean, _ = model.encode(torch.from_numpy(truth[:, None].astype(np.float32)))
        probability = model.reconstruction_probabilities(mean)[:, 0].numpy().astype(np.float64)
    np.testing.assert_allclose(
        result.errors["mse"], np.square(probability - truth).sum(axis=(1, 2)), rtol=1e-5
    )
    # A Bernoulli sample: FP ~ sum of p over the free pixels (within 6 standard deviations).
    expected_fp = np.where(truth, 0.0, probability).sum(axis=(1, 2))
    spread = np.sqrt(np.where(truth, 0.0, probability * (1 - probability)).sum(axis=(1, 2)))
    assert np.all(np.abs(result.errors["fp"] - expected_fp) < 6 * spread + 1)
    assert not np.allclose(result.errors["mse"], np.round(result.errors["mse"]))
    other_seed = reconstruction_metrics(model, test, batch_size=4, seed=1)
    assert not np.array_equal(other_seed.errors["fp"], result.errors["fp"])
    np.testing.assert_array_equal(other_seed.errors["mse"], result.errors["mse"])


def test_encoder_without_decoder_has_no_reconstruction(tiny):
    test = load_split(tiny, "test")
    result = reconstruction_metrics(NearestRangeEncoder(), test)
    assert result.errors is None and result.method is None
    assert result.latents.shape == (len(test), 2)


def test_user_reconstruction_of_the_wrong_shape_fails_naming_the_encoder(tiny):
    test = load_split(tiny, "test")
    with pytest.raises(EncoderError, match=r"'shapes'.*true images"):
        reconstruction_metrics(WrongShapeEncoder(), test, label="shapes")


# -- bench_encoders and the CLI ------------------------------------------------------------------


def cli(dataset, encoders, out, *options):
    """``lidar-nav bench-encoders`` through :func:`lidar_nav_envs.cli.main`.

    A user error (exit 2, one line on stderr) is raised as ``SystemExit(that line)``.
    """
    arguments = ["--dataset", str(dataset), "--encoders", encoders, "--out", str(out)]
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr):
        code = main(["bench-encoders", *arguments, *options])
    if code:  # progress bars may come first; the error is the last line
        last = stderr.getvalue().strip().splitlines()[-1]
        assert code == 2 and "Traceback" not in stderr.getvalue(), (code, last)
        raise SystemExit(last.removeprefix("lidar-nav "))
    return code


SUCCESS_CURVES = {0: [0.1, 0.9, 0.2, 0.4, 0.6, 0.6, 0.6], 1: [0.1, 0.2, 0.8, 0.8, 0.8, 0.8, 0.8]}
"""Two seeds' evaluation success rates, epoch by epoch (late success 0.48 and 0.8)."""


def write_experiment(folder, encoder):
    """A fake RL experiment: two seeds of one latent setup plus a setup without an encoder."""
    setups = {
        "range-vae": {"observation": "latent", "encoder": encoder},
        "no-pretraining": {"observation": "range-encoder", "encoder": None},
    }
    folder.mkdir()
    (folder / "experiment.json").write_text(json.dumps({"setups": setups, "seeds": [0, 1]}))
    for setup in setups:
        for seed, curve in SUCCESS_CURVES.items():
            run = folder / setup / f"seed-{seed}"
            run.mkdir(parents=True)
            rows = ["epoch,steps,mean_reward,success_rate"]
            rows += [f"{e},{2000 * e},0.0,{s}" for e, s in enumerate(curve, start=1)]
            (run / "evaluations.csv").write_text("\n".join(rows) + "\n")
    references = {
        "random": {"success_rate": 0.0, "mean_reward": -0.5},
        "pole-blind": {"success_rate": 0.2, "mean_reward": 0.0},
        "scripted-oracle": {"success_rate": 0.9, "mean_reward": 0.8},
    }
    (folder / "summary.json").write_text(json.dumps({"summary": {}, "references": references}))


def test_cli_benchmarks_models_and_user_encoders_end_to_end(tiny, tmp_path, capsys):
    experiment = tmp_path / "experiment"
    write_experiment(experiment, "test_encoder_eval:tiny_range_vae")
    out = tmp_path / "results"
    names = [
        "test_encoder_eval:tiny_range_vae",
        "test_encoder_eval:tiny_image_vae",
        "test_encoder_eval:PerfectImageEncoder",
        "test_encoder_eval:NearestRangeEncoder",
    ]
    matplotlib = pytest.importorskip("matplotlib")
    backend = matplotlib.get_backend()
    code = cli(
        str(tiny), ",".join(names), str(out), "--rl-results", str(experiment), "--seed", "0",
        "--no-agent-probes",
    )  # fmt: skip
    assert code == 0
    assert matplotlib.get_backend() == backend  # the figures switch no backend
    printed = capsys.readouterr().out
    assert "| encoder | input | k | active dims | FP (mean ± std) |" in printed
    assert "Welch" in printed
    for name in ("results.md", "results.csv", "results.json", "reconstructions.png", "errors.png"):
        assert (out / name).stat().st_size > 0, name
    for name in ("reconstructions.png", "errors.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
    assert (out / "results.md").read_text() in printed

    results = json.loads((out / "results.json").read_text())
    entries = {entry["name"]: entry for entry in results["encoders"]}
    assert list(entries) == names
    assert results["dataset"]["scans"] == {"train": 16, "validation": 8, "test": 8}
    rvae, ivae, perfect, nearest = (entries[n] for n in names)
    assert rvae["reconstruction"].startswith("range VAE") and rvae["image_size"] == 320
    assert ivae["reconstruction"].startswith("image VAE") and ivae["image_size"] == 64
    assert perfect["fp"] == {"mean": 0.0, "std": 0.0, "n": 8}
    assert perfect["mse"]["mean"] == 0.0 and perfect["fn"]["mean"] == 0.0
    assert nearest["fp"] is None and nearest["reconstruction"] is None
    assert nearest["probe_obstacle"]["r2"] > 0.95
    activity = rvae["latent_activity"]
    assert activity["latent_dim"] == 4 and len(activity["variances"]) == 4
    assert activity["active"] == sum(v > activity["threshold"] for v in activity["variances"])
    assert nearest["probe_obstacle"]["lambda_source"] == "validation"
    assert rvae["mse"]["mean"] > 0 and len(results["per_scan"][names[0]]["mse"]) == 8
    # Welch: every pair of the three encoders with reconstructions, for each metric.
    assert len(results["welch"]) == 3 * 3
    assert {(row["a"], row["b"]) for row in results["welch"]} == {
        (names[0], names[1]),
        (names[0], names[2]),
        (names[1], names[2]),
    }
    assert "different image geometries" in printed
    # RL: the experiment's late success (the mean of each seed's last 5 evaluations: 0.48, 0.8)
    assert rvae["rl"]["success"] == pytest.approx(0.64)
    assert set(rvae["rl"]) == {"setup", "seeds", "success"}
    assert rvae["rl"]["setup"] == "range-vae" and rvae["rl"]["seeds"] == 2
    assert "RL late success" in printed and "late success" in printed
    assert ivae["rl"] is None

    with (out / "results.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [row["encoder"] for row in rows] == names
    assert rows[3]["fp_mean"] == "" and rows[2]["fp_mean"] == "0.0"
    assert float(rows[0]["rl_success"]) == pytest.approx(0.64)
    assert "rl_relative" not in rows[0]
    assert int(rows[0]["active_dims"]) == rvae["latent_activity"]["active"]


def test_latent_activity_counts_the_dimensions_that_vary_across_scans():
    from lidar_nav_envs.encoder_eval.latents import latent_activity

    rng = np.random.default_rng(0)
    n = 2000
    latents = np.stack(
        [rng.normal(0, 1, n), rng.normal(3, 0.3, n), np.full(n, 0.7), rng.normal(0, 0.05, n)],
        axis=1,
    )  # variances 1, 0.09, 0 (collapsed), 0.0025 (below the threshold)
    activity = latent_activity(latents)
    assert activity["active"] == 2 and activity["latent_dim"] == 4
    assert activity["variances"][2] == pytest.approx(0.0, abs=1e-20)
    assert activity["variances"][0] == pytest.approx(1.0, rel=0.1)
    assert latent_activity(latents, threshold=0.001)["active"] == 3
    assert latent_activity(latents[:1])["active"] is None  # no spread from one scan
    with pytest.raises(ValueError, match=r"\(N, k\)"):
        latent_activity(latents[:, 0])


def test_bench_takes_objects_a_success_mapping_and_max_scans(tiny, tmp_path):
    encoder = NearestRangeEncoder()
    results = bench_encoders(
        tiny,
        [encoder, "test_encoder_eval:tiny_range_vae"],
        tmp_path / "out",
        max_scans=5,
        rl_results={"NearestRangeEncoder": 0.5},
        progress=False,
        agent_probes=False,
    )
    assert results["dataset"]["scans"] == {"train": 5, "validation": 5, "test": 5}
    first, second = results["encoders"]
    assert first["name"] == "NearestRangeEncoder"
    assert first["rl"] == {"setup": None, "seeds": None, "success": 0.5}
    assert second["rl"] is None
    assert len(results["per_scan"]["test_encoder_eval:tiny_range_vae"]["fp"]) == 5
    assert results["welch"] == []
    assert "No pair of encoders" in (tmp_path / "out" / "results.md").read_text()


def test_read_rl_experiment_takes_the_experiments_late_success_of_each_seed(tmp_path):
    write_experiment(tmp_path / "exp", "image-vae-simple-k16")
    experiment = read_rl_experiment(tmp_path / "exp")
    entry = experiment["encoders"]["image-vae-simple-k16"]
    assert entry["per_seed"] == pytest.approx({"seed-0": 0.48, "seed-1": 0.8})
    # the one figure of the package: the experiment's summary gives the same late successes
    from lidar_nav_envs.experiment.reporting import summarize_setup

    curves = list(SUCCESS_CURVES.values())
    summary = summarize_setup(curves, [[0.0] * len(c) for c in curves])
    assert list(entry["per_seed"].values()) == summary["late_success"]
    assert entry["success"] == pytest.approx(summary["late_success_mean"])
    assert experiment["setups"]["no-pretraining"]["encoder"] is None
    assert experiment["references"]["pole-blind"]["success_rate"] == 0.2


def test_unknown_encoder_name_fails_listing_the_bundled_models(tiny, tmp_path):
    with pytest.raises(KeyError, match=r"no-such-model.*bundled models"):
        bench_encoders(tiny, ["no-such-model"], tmp_path / "out", progress=False)
    with pytest.raises(SystemExit, match=r"no-such-model.*bundled models"):
        cli(str(tiny), "no-such-model", str(tmp_path / "out"))
    assert not (tmp_path / "out" / "results.md").exists()


def test_unimportable_encoder_fails_naming_it(tiny, tmp_path):
    with pytest.raises(EncoderError, match="test_encoder_eval:missing"):
        bench_encoders(tiny, ["test_encoder_eval:missing"], tmp_path / "out", progress=False)


def test_range_encoder_for_another_lidar_fails_naming_it(tiny, tmp_path):
    with pytest.raises(EncoderError, match=r"'test_encoder_eval:range_vae_360'.*360 beams.*1080"):
        bench_encoders(
            tiny,
            ["test_encoder_eval:NearestRangeEncoder", "test_encoder_eval:range_vae_360"],
            tmp_path / "out",
            progress=False,
        )
    with pytest.raises(SystemExit, match=r"range_vae_360.*360 beams"):
        cli(str(tiny), "test_encoder_eval:range_vae_360", str(tmp_path / "out"))


def test_dataset_without_a_test_split_fails_clearly(no_test_split, tmp_path):
    with pytest.raises(DatasetError, match="no rooms in its 'test' split"):
        bench_encoders(
            no_test_split, ["test_encoder_eval:NearestRangeEncoder"], tmp_path, progress=False
        )
    with pytest.raises(SystemExit, match="'test' split"):
        cli(str(no_test_split), "test_encoder_eval:NearestRangeEncoder", str(tmp_path))


def test_missing_preset_dataset_says_how_to_collect_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit, match="lidar-nav collect --preset simple --out data/simple"):
        cli("simple", "test_encoder_eval:NearestRangeEncoder", "results")


def test_recorded_scans_without_a_pole_leave_the_pole_probe_empty(tmp_path):
    """Real recordings have no pole: the pole probe is "not available", the rest is scored."""
    from lidar_nav_envs.datasets import import_recording
    from lidar_nav_envs.readers import RecordedScans

    rng = np.random.default_rng(0)
    recording = RecordedScans(
        ranges=rng.uniform(0.5, 12.0, size=(60, 180)).astype(np.float32),
        angles=np.radians(np.arange(-90.0, 90.0)),
        max_range=50.0,
        poses=np.column_stack([np.arange(60) * 0.5, np.zeros(60), np.zeros(60)]),
        timestamps=np.arange(60.0),
        source="synthetic",
    )
    with pytest.warns(UserWarning, match="could not be checked"):  # a single straight pass
        import_recording(recording, tmp_path / "real", block_scans=10, seed=0)
    results = bench_encoders(
        tmp_path / "real", [NearestRangeEncoder()], tmp_path / "out", progress=False, max_scans=20
    )
    (entry,) = results["encoders"]
    assert entry["probe_target"]["r2"] is None and entry["probe_target"]["n_test"] == 0
    # no oracle plays recorded scans: the agent probes are skipped, saying so in one line
    assert results["agent_probes"] is None and entry["reward_auc_linear"] is None
    assert "agent probes skipped" in results["agent_probes_note"]
    assert "\n" not in results["agent_probes_note"]
    assert results["agent_probes_note"] in (tmp_path / "out" / "results.md").read_text()
    assert entry["bench_cpu_seconds"] > 0
    assert entry["probe_obstacle"]["n_test"] > 0


# -- extending the probes ------------------------------------------------------------------------


def mean_range(dataset):
    """A probe target for the tests: the mean range of each scan (metres)."""
    return dataset.ranges.astype(np.float64).mean(axis=1)


def test_a_new_probe_target_is_one_more_registry_entry(tiny):
    splits = {name: load_split(tiny, name) for name in ("train", "validation", "test")}
    extra = ProbeTarget("mean_range", "mean-range", "Mean range", "mean range (m)", mean_range)
    targets = (*PROBE_TARGETS, extra)
    values = probe_targets(splits, targets)
    assert set(values["test"]) == {"target", "obstacle", "mean_range"}
    encoder = NearestRangeEncoder()  # latent[1] is the mean range itself
    latents = {name: encoder.encode(split.ranges)[0] for name, split in splits.items()}
    probes = probe_latents(latents, values, targets)
    assert probes["mean_range"].r2 > 0.999 and probes["mean_range"].lambda_source == "validation"
    assert probes["obstacle"].r2 > 0.95
    assert extra.key == "probe_mean_range"


# -- the report of committed results ---------------------------------------------------------------

COMMITTED = Path(__file__).resolve().parents[1] / "results" / "encoders"


@pytest.mark.parametrize(
    "name", ["simple", "cluttered", "real", "simple-agent-probes", "simple-agent-probes-image"]
)
def test_report_writers_reproduce_the_committed_reports(name):
    """results.md and results.csv written again from a committed results.json are unchanged."""
    folder = COMMITTED / name
    if not (folder / "results.json").exists():
        pytest.skip(f"no committed results in {folder}")
    results = json.loads((folder / "results.json").read_text())
    assert results_markdown(results) == (folder / "results.md").read_text()
    assert results_csv(results) == (folder / "results.csv").read_text()


# -- one implementation each; the old module name --------------------------------------------------

PACKAGE = Path(encoder_eval.__file__).parent


def _names_in(tree: ast.AST) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            names.add(node.id)
        elif isinstance(node, ast.Attribute):
            names.add(node.attr)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update(alias.name for alias in node.names)
            if isinstance(node, ast.ImportFrom) and node.module:
                names.add(node.module)
    return names


@pytest.mark.parametrize("path", sorted(PACKAGE.glob("*.py")), ids=lambda p: p.name)
def test_the_benchmark_uses_the_shared_helpers_instead_of_its_own_copies(path):
    """Progress bars through progress.track, figures through plotting, seeds through seeds,
    Welch's test through scipy: no private tqdm helper, no pyplot or backend switch, no seed
    salt or generator of its own, no hand-written special functions."""
    tree = ast.parse(path.read_text())
    names = _names_in(tree)
    assert not {"tqdm", "tqdm.auto"} & names, "a progress bar of its own: use progress.track"
    assert not {"matplotlib.pyplot", "pyplot", "use", "Agg"} & names, "use lidar_nav_envs.plotting"
    assert "default_rng" not in names, "derive generators with seeds.stream"
    assert not {"lgamma", "erfc", "betainc"} & names, "use scipy.stats"
    salts = {seeds.BENCHMARK_SAMPLES, seeds.BENCHMARK_SUBSET, seeds.BENCHMARK_FIGURES}
    literals = {
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and type(node.value) is int
    }
    assert not salts & literals, "a seed salt written out: use the constant of lidar_nav_envs.seeds"


def test_capped_splits_are_seeded_subsets_in_scan_order(tiny):
    train, test = load_split(tiny, "train"), load_split(tiny, "test")
    assert subset(train, 100, seed=0) is train
    first, again, other = (subset(train, 5, seed=s) for s in (3, 3, 4))
    rows = {tuple(r): i for i, r in enumerate(map(tuple, train.ranges))}
    picked = [rows[tuple(r)] for r in first.ranges]
    assert len(picked) == 5 and picked == sorted(picked)
    np.testing.assert_array_equal(first.target_relative, train.target_relative[picked])
    np.testing.assert_array_equal(again.ranges, first.ranges)
    assert not np.array_equal(other.ranges, first.ranges)
    assert len(subset(test, 5, seed=3)) == 5


def test_importing_the_benchmark_loads_neither_torch_nor_scipy_nor_matplotlib():
    code = (
        "import sys, lidar_nav_envs.encoder_eval\n"
        "loaded = {'torch', 'scipy', 'matplotlib'} & {m.split('.')[0] for m in sys.modules}\n"
        "assert not loaded, loaded\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
