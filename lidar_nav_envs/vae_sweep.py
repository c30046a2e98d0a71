"""A sweep of VAE trainings: every grid point trains, exports and benchmarks one VAE.

A grid point is a :class:`~lidar_nav_envs.vae_training.TrainingConfig` (a latent size and a
beta on one base configuration). Its job (:func:`sweep_point`, run by
:func:`lidar_nav_envs.cluster.run_jobs` in this process, local workers or on a Ray cluster)
trains the VAE in its storage workspace (resumable: a retried or re-run job continues from
its checkpoint), exports it (:func:`~lidar_nav_envs.vae_training.export_pretrained`) and scores
the exported model with the encoder benchmark
(:func:`~lidar_nav_envs.encoder_eval.bench_encoders`: reconstruction, probes, pole metrics).

Where things land:

- the driver's folder ``<out>``: ``points/<name>/point.json`` (the point's configuration and
  figures), ``points/<name>/model.json`` (the exported sidecar), ``points/<name>/log.csv``
  (the training's losses per epoch), ``points/<name>/benchmark/``
  (``results.md``, ``results.csv``, ``results.json`` and the figures), and ``sweep.md`` /
  ``sweep.json`` (one row per finished point, rewritten as points finish);
- the storage (``<storage>/<name>/``): ``run/`` (the training run folder with its checkpoint),
  ``model/`` (``<name>.safetensors`` and its sidecar) and ``benchmark/``.

The dataset folder must be readable on every node that runs a job (a shared path). A re-run
skips points whose ``point.json`` in ``<out>`` records the same configuration.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from lidar_nav_envs.cluster import (
    DEFAULT_RETRIES,
    JobOutput,
    folder_files,
    run_jobs,
)
from lidar_nav_envs.io import write_json, write_text
from lidar_nav_envs.storage import Storage
from lidar_nav_envs.vae_training import TrainingConfig

POINT_FILE = "point.json"
"""A finished point's record in ``<out>/points/<name>/``."""

BENCHMARK_FILES = (
    "results.md",
    "results.csv",
    "results.json",
    "reconstructions.png",
    "errors.png",
)
"""What a point sends back of its benchmark folder (figures where plotting is installed)."""


@dataclass(frozen=True)
class SweepPoint:
    """One VAE of a sweep: what to train, on which data, where to keep it, how to score it.

    Attributes:
        training: the training run (its budget included).
        dataset: a dataset folder (``lidar-nav collect``) readable on every node.
        storage: where the run, the exported weights and the benchmark stay (a
            :class:`~lidar_nav_envs.storage.Storage` URI).
        bench_max_scans: at most this many scans per split in the benchmark (``None``: all).
        threads: torch threads of the job (``None``: torch's choice).
    """

    training: TrainingConfig
    dataset: str
    storage: str
    bench_max_scans: int | None = None
    threads: int | None = None

    @property
    def key(self) -> str:
        """The point's name: ``<model>-vae-k<latent>-beta<beta>``, e.g. ``range-vae-k16-beta3``."""
        training = self.training
        return f"{training.model}-vae-k{training.latent_dim}-beta{training.beta:g}"

    def record(self) -> dict[str, Any]:
        """What a finished point must match to be skipped on a re-run (JSON)."""
        return json.loads(
            json.dumps(
                {
                    "training": asdict(self.training),
                    "dataset": self.dataset,
                    "bench_max_scans": self.bench_max_scans,
                }
            )
        )


def plan_sweep(
    base: TrainingConfig,
    *,
    latent_dims: Sequence[int],
    betas: Sequence[float],
    dataset: str | os.PathLike,
    storage: str,
    bench_max_scans: int | None = None,
    threads: int | None = None,
) -> list[SweepPoint]:
    """One point per (latent size, beta), in that order; ``base`` gives every other field."""
    if not latent_dims or not betas:
        raise ValueError("a sweep needs at least one latent size and one beta")
    points = [
        SweepPoint(
            training=replace(base, latent_dim=int(latent), beta=float(beta)),
            dataset=str(Path(dataset).resolve()),  # the same folder in every worker
            storage=Storage(storage).uri,
            bench_max_scans=bench_max_scans,
            threads=threads,
        )
        for latent in latent_dims
        for beta in betas
    ]
    keys = [point.key for point in points]
    if len(set(keys)) != len(keys):
        raise ValueError(f"the sweep's grid repeats a point: {keys}")
    return points


def sweep_point(point: SweepPoint) -> JobOutput:
    """Train (or resume), export and benchmark one point; returns its files for the driver."""
    import torch

    from lidar_nav_envs import pretrained
    from lidar_nav_envs.encoder_eval import bench_encoders
    from lidar_nav_envs.run_folder import CONFIG_FILE
    from lidar_nav_envs.vae_training import export_pretrained, train_vae

    if point.threads is not None:
        torch.set_num_threads(point.threads)
    name = point.key
    with Storage(point.storage).workspace(name) as workspace:
        run_dir = workspace.folder / "run"
        train_vae(
            point.training,
            point.dataset,
            run_dir,
            resume=(run_dir / CONFIG_FILE).exists(),
            on_checkpoint=workspace.save,
        )
        model_dir = workspace.folder / "model"
        sidecar_path = export_pretrained(
            run_dir, name, model_dir, notes=f"a point of a VAE sweep: {name}"
        )
        bench_dir = workspace.folder / "benchmark"
        results = bench_encoders(
            point.dataset,
            [pretrained.load(name, folder=model_dir)],
            bench_dir,
            max_scans=point.bench_max_scans,
            seed=point.training.seed,
            progress=False,
        )
        sidecar = json.loads(sidecar_path.read_text())
        summary = _point_row(point, sidecar, results["encoders"][0])
        prefix = f"points/{name}"
        files = {
            f"{prefix}/model.json": sidecar_path.read_bytes(),
            **folder_files(run_dir, ["log.csv"], under=prefix),
            **folder_files(bench_dir, BENCHMARK_FILES, under=f"{prefix}/benchmark"),
            f"{prefix}/{POINT_FILE}": _json_bytes({"point": point.record(), "row": summary}),
        }
    return JobOutput(key=name, summary=summary, files=files)


def _json_bytes(data: Any) -> bytes:
    return (json.dumps(data, indent=2, sort_keys=True) + "\n").encode()


def _mean(entry: dict[str, Any], metric: str) -> float | None:
    value = entry.get(metric)
    return None if value is None else value.get("mean")


def _point_row(point: SweepPoint, sidecar: dict[str, Any], entry: dict[str, Any]) -> dict[str, Any]:
    """The sweep table's row of a point: its grid values, budget, losses and benchmark."""
    probe = entry.get("probe_target") or {}
    pole = entry.get("pole_information") or {}
    return {
        "name": point.key,
        "model": point.training.model,
        "latent_dim": point.training.latent_dim,
        "beta": point.training.beta,
        "images_seen": sidecar["training"]["images_seen"],
        "validation_loss": sidecar["losses"]["final_validation"],
        "fp": _mean(entry, "fp"),
        "fn": _mean(entry, "fn"),
        "mse": _mean(entry, "mse"),
        "pole_probe_r2": probe.get("r2"),
        "pole_information": pole or None,
        "weights": Storage(point.storage).location(f"{point.key}/model"),
    }


def _finished_row(point: SweepPoint, out: Path) -> dict[str, Any] | None:
    """The row of a point that ``out`` shows to be finished with this configuration."""
    path = out / "points" / point.key / POINT_FILE
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return record.get("row") if record.get("point") == point.record() else None


def _number(value: Any, digits: int) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}f}"


def sweep_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The sweep table: one line per point (reconstruction means on the test split)."""
    lines = [
        "| point | model | k | beta | images seen | validation -ELBO (nats/scan) | FP | FN | "
        "MSE | pole probe R^2 |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row['name']} | {row['model']} | {row['latent_dim']} | {row['beta']:g} | "
            f"{row['images_seen']:,} | {_number(row['validation_loss'], 1)} | "
            f"{_number(row['fp'], 1)} | {_number(row['fn'], 1)} | {_number(row['mse'], 1)} | "
            f"{_number(row['pole_probe_r2'], 3)} |"
        )
    return "\n".join(lines) + "\n"


def run_sweep(
    points: Sequence[SweepPoint],
    out: str | os.PathLike,
    *,
    workers: int = 1,
    ray_address: str | None = None,
    retries: int = DEFAULT_RETRIES,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the points not yet finished in ``out``; write ``sweep.md`` / ``sweep.json`` as they
    finish; returns every point's row, in grid order.

    ``on_result(row)`` is called for each point that finishes now, in completion order.
    """
    out = Path(out)
    rows = {point.key: _finished_row(point, out) for point in points}
    todo = [point for point in points if rows[point.key] is None]

    def write_table() -> None:
        done = [rows[point.key] for point in points if rows[point.key] is not None]
        write_json(out / "sweep.json", {"points": done, "planned": [p.key for p in points]})
        write_text(out / "sweep.md", sweep_markdown(done))

    write_table()
    for output in run_jobs(
        sweep_point, todo, workers=workers, ray_address=ray_address, retries=retries, out=out
    ):
        rows[output.key] = dict(output.summary)
        write_table()
        if on_result is not None:
            on_result(rows[output.key])
    return [rows[point.key] for point in points]


__all__ = [
    "BENCHMARK_FILES",
    "POINT_FILE",
    "SweepPoint",
    "plan_sweep",
    "run_sweep",
    "sweep_markdown",
    "sweep_point",
]
