"""The pole metrics over a VAE's training: does it start to carry the pole, and when?

:func:`pole_curve` scores every weight snapshot a training run kept (``lidar-nav train-vae
--snapshot-every N``) with the same pole metrics as the benchmark
(:mod:`~lidar_nav_envs.encoder_eval.pole`), writes ``pole_curve.csv`` (one row per snapshot) and
``pole_curve.png`` (the figures against the training images seen). Several runs can share one
figure, so the paper's ELBO and a variant are seen side by side.

It resumes: the CSV is written after every snapshot, and a later call with the same dataset,
``max_scans`` and ``seed`` (recorded in ``pole_curve.json``) scores only the snapshots the CSV
does not hold yet, e.g. those a training run kept since (an image VAE's snapshot takes about a
minute on one core).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from lidar_nav_envs.encoder_eval.errors import BenchmarkError
from lidar_nav_envs.encoder_eval.probes import probe_targets
from lidar_nav_envs.encoder_eval.report import active_dims
from lidar_nav_envs.encoder_eval.rl_results import rl_lookup
from lidar_nav_envs.encoder_eval.run import RunSettings, pole_truth, score_encoder
from lidar_nav_envs.encoder_eval.splits import load_splits, resolve_dataset
from lidar_nav_envs.io import read_csv_rows, write_csv_rows, write_json
from lidar_nav_envs.plotting import MISSING_MATPLOTLIB, new_figure, plotting_available, save_figure
from lidar_nav_envs.preprocessing import DEFAULT_IMAGE_CONFIG
from lidar_nav_envs.progress import track

CURVE_COLUMNS = (
    "run",
    "images_seen",
    "pole_probability",
    "wall_probability",
    "near_pole_fraction",
    "near_pole_chance",
    "pole_range_error",
    "other_range_error",
    "mlp_r2_baseline",
    "mlp_r2_latent",
    "mlp_r2_combined",
    "mlp_gain",
    "ridge_gain",
    "knn_gain",
    "active_dims",
    "reconstruction_mse",
)


def _row(run: str, images: int, entry: dict[str, Any]) -> dict[str, Any]:
    rec = entry.get("pole_reconstruction") or {}
    info = entry.get("pole_information") or {}
    mlp = info.get("mlp") or {}
    return {
        "run": run,
        "images_seen": images,
        **{key: rec.get(key, math.nan) for key in CURVE_COLUMNS[2:8]},
        "mlp_r2_baseline": (mlp.get("baseline") or {}).get("r2", math.nan),
        "mlp_r2_latent": (mlp.get("latent") or {}).get("r2", math.nan),
        "mlp_r2_combined": (mlp.get("combined") or {}).get("r2", math.nan),
        "mlp_gain": mlp.get("gain", math.nan),
        "ridge_gain": (info.get("ridge") or {}).get("gain", math.nan),
        "knn_gain": (info.get("knn") or {}).get("gain", math.nan),
        "active_dims": active_dims(entry),
        "reconstruction_mse": (entry.get("mse") or {}).get("mean", math.nan),
    }


def pole_curve(
    run_dirs: Sequence[str | os.PathLike],
    dataset_folder: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    max_scans: int | None = 4000,
    seed: int = 0,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Score every snapshot of every run; write ``pole_curve.csv`` and ``pole_curve.png``.

    Args:
        run_dirs: VAE training runs with snapshots (labelled by their folder names).
        dataset_folder: a collected dataset with a target pole (SimpleRoom or ClutteredRoom).
        out_dir: where the curve goes (created).
        max_scans: at most this many scans per split (a seeded subset, as the benchmark's).

    Returns:
        The CSV's rows.

    Raises:
        BenchmarkError: a run has no snapshots, or the dataset has no target pole.
    """
    from lidar_nav_envs.vae_training import list_snapshots, snapshot_model

    splits = load_splits(resolve_dataset(dataset_folder), max_scans, seed)
    pole = pole_truth(splits, seed)
    if pole is None:
        raise BenchmarkError(
            f"{dataset_folder} has no target pole (recorded scans, or an env whose pole size is "
            "unknown): the pole curve needs a SimpleRoom or ClutteredRoom dataset"
        )
    settings = RunSettings(seed, 64, DEFAULT_IMAGE_CONFIG, False, ())
    targets = probe_targets(dict(splits.named()))
    out = Path(out_dir)
    scored = _scored_rows(out, _settings_record(splits.test.collection, max_scans, seed))
    rows = []
    for run_dir in run_dirs:
        snapshots = list_snapshots(run_dir)
        if not snapshots:
            raise BenchmarkError(
                f"{run_dir} has no snapshots: train with lidar-nav train-vae --snapshot-every N"
            )
        label = Path(run_dir).name
        for images, _ in track(snapshots, enabled=progress, description=f"pole curve {label}"):
            if (label, images) not in scored:
                model = snapshot_model(run_dir, images)
                score = score_encoder(
                    model, label, splits, targets, rl_lookup(None), settings, pole
                )
                scored[label, images] = _row(label, images, score.entry)
                # kept at once, with every row scored before (an interrupted call loses none)
                write_csv_rows(out / CURVE_CSV, list(scored.values()), CURVE_COLUMNS)
            rows.append(scored[label, images])
    write_csv_rows(out / CURVE_CSV, rows, CURVE_COLUMNS)  # this call's snapshots, in order
    plot_pole_curve(out / "pole_curve.png", rows)
    return rows


CURVE_CSV = "pole_curve.csv"
CURVE_SETTINGS = "pole_curve.json"
"""Beside the CSV: the dataset's collection, ``max_scans`` and ``seed`` its rows were scored
with."""


def _settings_record(collection: dict[str, Any], max_scans: int | None, seed: int) -> dict:
    """What the rows depend on besides the snapshot: the dataset (its collection settings, not
    its path), the subset size and the seed."""
    return {"collection": collection, "max_scans": max_scans, "seed": int(seed)}


def _scored_rows(out: Path, settings: dict[str, Any]) -> dict[tuple[str, int], dict[str, Any]]:
    """The rows of an earlier call with the same settings, by (run, images seen); none
    otherwise, and then ``settings`` are recorded for this call's rows (after the earlier
    rows are removed, so that a CSV beside the settings was always scored with them)."""
    path = out / CURVE_SETTINGS
    earlier = json.loads(path.read_text()) if path.is_file() else None
    if earlier != settings:
        (out / CURVE_CSV).unlink(missing_ok=True)
        write_json(path, settings)
        return {}
    rows = {}
    for raw in read_csv_rows(out / CURVE_CSV):
        if set(raw) != set(CURVE_COLUMNS):
            return {}  # written by another version of the curve: score again
        row: dict[str, Any] = {
            key: float(value) if value else math.nan
            for key, value in raw.items()
            if key not in ("run", "images_seen", "active_dims")
        }
        row["run"] = raw["run"]
        row["images_seen"] = int(raw["images_seen"])
        row["active_dims"] = int(raw["active_dims"]) if raw["active_dims"] else None
        rows[row["run"], row["images_seen"]] = {key: row[key] for key in CURVE_COLUMNS}
    return rows


def plot_pole_curve(path: Path, rows: Sequence[dict[str, Any]]) -> str:
    """Two panels over training images: pole reconstruction, pole information (MLP gain)."""
    if not plotting_available():
        return MISSING_MATPLOTLIB
    figure, (left, right) = new_figure(1, 2, figsize=(10.0, 4.0))
    for run in dict.fromkeys(r["run"] for r in rows):
        mine = [r for r in rows if r["run"] == run]
        images = [r["images_seen"] for r in mine]
        (line,) = left.plot(images, [r["near_pole_fraction"] for r in mine], marker="o",
                            label=f"{run}: sample near pole")  # fmt: skip
        left.plot(images, [r["near_pole_chance"] for r in mine], ls=":", color=line.get_color(),
                  label=f"{run}: chance")  # fmt: skip
        right.plot(images, [r["mlp_gain"] for r in mine], marker="o", color=line.get_color(),
                   label=f"{run}: MLP")  # fmt: skip
        right.plot(images, [r["ridge_gain"] for r in mine], ls="--", color=line.get_color(),
                   label=f"{run}: ridge")  # fmt: skip
    left.set(xlabel="training images", ylabel="fraction of test scans", ylim=(0, 1.02),
             title="pole in the reconstruction")  # fmt: skip
    right.axhline(0.0, color="grey", lw=0.8)
    right.set(xlabel="training images", ylabel="R^2(latent + baseline) - R^2(baseline)",
              title="pole in the latent (gain over pole-blind)")  # fmt: skip
    left.legend(fontsize=7)
    right.legend(fontsize=7)
    figure.tight_layout()
    save_figure(path, figure)
    return str(path)


__all__ = ["CURVE_COLUMNS", "CURVE_CSV", "CURVE_SETTINGS", "plot_pole_curve", "pole_curve"]
