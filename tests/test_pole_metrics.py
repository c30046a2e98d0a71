"""Pole metrics on hand-made cases whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from lidar_nav_envs.datasets import collect, load_split, preset
from lidar_nav_envs.encoder_eval.pole import (
    PoleReconstructionAccumulator,
    near_point_occupied,
    pole_beams,
    pole_blind_features,
    pole_information,
    pole_pixels,
)
from lidar_nav_envs.preprocessing import OccupancyImageConfig, occupancy_images

CONFIG = OccupancyImageConfig()
RADIUS = 0.1


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pole-data")
    collect(preset("simple", rooms=40, trajectories_per_room=3, max_steps=8, seed=3), folder)
    return folder


@pytest.fixture(scope="module")
def splits(folder):
    return {s: load_split(folder, s) for s in ("train", "validation", "test")}


def _truth(split):
    lidar = split.lidar_config()
    pole = pole_beams(split.ranges, split.target_relative, lidar, radius=RADIUS)
    return lidar, pole, *pole_pixels(split.ranges, pole, lidar, CONFIG)


def test_pole_beams_end_on_the_pole(splits):
    _, pole, on_pole, walls = _truth(splits["test"])
    assert pole.any(axis=1).mean() > 0.9  # a convex room: the pole is nearly always in view
    assert not (on_pole & walls).any()
    assert (on_pole.sum(axis=(1, 2)) < walls.sum(axis=(1, 2))).all()


def _reconstruction(split, expected, samples):
    lidar = split.lidar_config()
    accumulator = PoleReconstructionAccumulator(lidar, CONFIG, radius=RADIUS)
    chance = split.target_relative[::-1]
    accumulator.add(split.ranges, split.target_relative, chance, expected, samples)
    return accumulator.result()


def test_a_decoder_that_draws_the_pole_exactly(splits):
    test = splits["test"]
    truth = occupancy_images(test.ranges, test.lidar_config(), CONFIG)
    result = _reconstruction(test, truth.astype(float), truth)
    assert result.pole_probability == 1.0 and result.wall_probability == 1.0
    assert result.near_pole_fraction == 1.0
    assert result.scans > 0.5 * len(test)


def test_a_decoder_that_never_draws_the_pole(splits):
    test = splits["test"]
    _, _, _, walls = _truth(test)
    result = _reconstruction(test, walls.astype(float), walls)
    assert result.pole_probability == 0.0 and result.wall_probability == 1.0
    # Scored scans have no wall within 0.3 m of the pole: nothing can be near it by chance.
    assert result.near_pole_fraction == 0.0


def test_near_point_occupied_is_exact_on_single_pixels():
    images = np.zeros((3, 320, 320), bool)
    images[0, 150, 160] = True  # centre (x, y) = ((160 - 150 - 0.5), (160 - 160 - 0.5)) * 0.0625
    point = np.array([[9.5 * 0.0625, -0.5 * 0.0625]])
    shifts = np.array([[0.0, 0.0], [0.0, 0.0], [0.31, 0.0]])
    near = near_point_occupied(images, point + shifts, CONFIG, 0.3)
    assert near.tolist() == [True, False, False]
    assert not near_point_occupied(images[:1], np.full((1, 2), np.nan), CONFIG, 0.3)[0]


def _information(splits, latent_of, seed=0):
    rng = np.random.default_rng(seed)
    latents, baselines, targets = {}, {}, {}
    for name, split in splits.items():
        lidar = split.lidar_config()
        pole = pole_beams(split.ranges, split.target_relative, lidar, radius=RADIUS)
        baselines[name] = pole_blind_features(split.ranges, pole, lidar)
        latents[name] = latent_of(split, baselines[name], rng)
        targets[name] = split.target_relative
    return pole_information(latents, baselines, targets, rng=np.random.default_rng(1))


def test_a_latent_holding_the_pole_position_gains_over_the_baseline(splits):
    info = _information(
        splits, lambda s, b, rng: s.target_relative + rng.normal(0, 0.1, s.target_relative.shape)
    )
    assert info.ridge["latent"].r2 > 0.95
    assert info.gain("ridge") > 0.3 and info.gain("knn") > 0.3 and info.gain("mlp") > 0.3
    assert info.ridge["baseline"].r2 < 0.8  # the room alone does not give the pole away


def test_a_latent_of_the_room_centre_scores_no_better_than_the_baseline(splits):
    def room_centre(split, baseline, rng):  # the centre of the pole-free scan's bounding box
        return np.stack([baseline[:, 0] + baseline[:, 1], baseline[:, 2] + baseline[:, 3]], 1) / 2

    info = _information(splits, room_centre)
    assert info.ridge["latent"].r2 <= info.ridge["baseline"].r2 + 0.02
    assert abs(info.gain("ridge")) < 0.05 and info.gain("mlp") < 0.05


def test_pole_curve_scores_every_snapshot_and_draws_the_figure(folder, tmp_path, monkeypatch):
    import json

    pytest.importorskip("torch")
    from lidar_nav_envs.encoder_eval.pole_curve import pole_curve
    from lidar_nav_envs.vae_training import TrainingConfig, train_vae

    run = tmp_path / "run"
    config = TrainingConfig(
        model="range", latent_dim=4, epochs=1, batch_size=16, precision="fp32",
        validation_scans=16, snapshot_every_images=96, small_object_weight=20.0,
    )  # fmt: skip
    train_vae(config, folder, run)
    rows = pole_curve([run], folder, tmp_path / "curve", max_scans=200, progress=False)
    assert [r["images_seen"] for r in rows] == sorted({r["images_seen"] for r in rows})
    assert len(rows) >= 2 and all(r["run"] == "run" for r in rows)
    assert all(0.0 <= r["near_pole_fraction"] <= 1.0 for r in rows)
    assert all(np.isfinite(r["mlp_gain"]) and np.isfinite(r["ridge_gain"]) for r in rows)
    assert (tmp_path / "curve" / "pole_curve.csv").exists()
    assert (tmp_path / "curve" / "pole_curve.png").stat().st_size > 1000
    assert all(r["active_dims"] in range(5) for r in rows)

    # Resumes: a second call scores only the snapshots the CSV lacks, with the same settings.
    import lidar_nav_envs.encoder_eval.pole_curve as module

    calls = []
    score = module.score_encoder
    monkeypatch.setattr(module, "score_encoder", lambda *a, **k: calls.append(1) or score(*a, **k))
    out = tmp_path / "curve"
    lines = (out / "pole_curve.csv").read_text().splitlines()
    (out / "pole_curve.csv").write_text("\n".join(lines[:-1]) + "\n")  # stopped before the last
    again = pole_curve([run], folder, out, max_scans=200, progress=False)
    assert len(calls) == 1
    assert [r["images_seen"] for r in again] == [r["images_seen"] for r in rows]
    for old, new in zip(rows, again, strict=True):
        assert old["active_dims"] == new["active_dims"]
        assert new["mlp_gain"] == pytest.approx(old["mlp_gain"], rel=1e-9)
    settings = json.loads((out / "pole_curve.json").read_text())
    assert len(module._scored_rows(out, settings)) == len(rows)
    assert module._scored_rows(out, {**settings, "max_scans": 100}) == {}  # other settings
    assert not (out / "pole_curve.csv").exists()  # no rows left beside settings they lack


def test_sidecars_with_and_without_pole_figures_load(tmp_path):
    import json
    import shutil

    from lidar_nav_envs import pretrained

    name = "range-vae-real-k16"  # real recordings have no target pole: never pole figures
    assert "pole_metrics" not in pretrained.metadata(name)  # an older sidecar: still loads
    shutil.copy(pretrained._folder() / f"{name}.json", tmp_path / f"{name}.json")
    pretrained.record_metrics(name, "pole_metrics", {"information": {"mlp": {"gain": 0.3}}},
                              tmp_path)  # fmt: skip
    recorded = json.loads((tmp_path / f"{name}.json").read_text())
    original = pretrained.metadata(name)
    assert recorded["pole_metrics"] == {"information": {"mlp": {"gain": 0.3}}}
    assert {k: v for k, v in recorded.items() if k != "pole_metrics"} == original
    with pytest.raises(KeyError, match="no sidecar"):
        pretrained.record_metrics(name, "pole_metrics", {}, tmp_path / "elsewhere")
