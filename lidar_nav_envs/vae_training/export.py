"""Export of a trained VAE: a run folder's model and what it was trained on (dataset, budget,
losses, machine), handed to :func:`lidar_nav_envs.pretrained.save`, which writes the bundled
form (``<name>.safetensors`` and the sidecar ``<name>.json``) that
:func:`lidar_nav_envs.pretrained.load` reads.

torch is imported only when a model is exported.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from lidar_nav_envs import pretrained
from lidar_nav_envs._runtime import machine_record
from lidar_nav_envs.datasets import split_size
from lidar_nav_envs.io import read_csv_rows
from lidar_nav_envs.run_folder import MACHINES
from lidar_nav_envs.vae_training.loop import validation_losses
from lidar_nav_envs.vae_training.run_folder import (
    RunError,
    run_config,
    snapshot_model,
    trained_model,
)

COLLECTION_ENTRIES = (
    "env_id",
    "source",
    "rooms",
    "trajectories_per_room",
    "max_steps",
    "block_scans",
    "seed",
)
"""What the sidecar's ``dataset`` entry keeps of the dataset's collection (where recorded)."""


def export_pretrained(
    run_dir: str | os.PathLike,
    name: str,
    folder: str | os.PathLike,
    *,
    command: str = "",
    notes: str = "",
    snapshot: int | None = None,
) -> Path:
    """Write a run's model as ``<name>.safetensors`` (float16) and ``<name>.json`` into
    ``folder`` (e.g. ``pretrained/``); returns the sidecar's path.

    By default the model of the run's checkpoint, with the losses of its last finished epoch.
    With ``snapshot``, the weights of the run's snapshot after that many training images
    (``--snapshot-every``), scored on the same validation scans as an epoch's end (the
    run's dataset folder must still be there); its ``final_train`` loss is ``None``, as no
    epoch's mean ends at a snapshot.
    """
    if snapshot is None:
        model, record, position = trained_model(run_dir)
        rows = read_csv_rows(Path(run_dir) / "log.csv")
        if not rows:
            raise RunError(f"{run_dir} has no finished epoch to export")
        last = rows[-1]
        losses = {
            "final_train": float(last["train_loss"]),
            "final_validation": float(last["validation_loss"]),
            "final_validation_reconstruction": float(last["validation_reconstruction"]),
            "final_validation_kl": float(last["validation_kl"]),
        }
    else:
        model, record, position, losses = _snapshot(run_dir, snapshot)
    details = {
        "beta": record["training"]["beta"],
        "dataset": _dataset_entry(record["dataset"]),
        "training": _training_entry(record, position),
        "losses": {**losses, "unit": "nats per scan (negative ELBO)"},
        "command": command,
        "notes": notes,
    }
    return pretrained.save(model, name, folder, details=details)


def _snapshot(run_dir: str | os.PathLike, images_seen: int):
    """A snapshot's model, the run's record, its position and its validation losses."""
    config, record = run_config(run_dir)
    model = snapshot_model(run_dir, images_seen)  # refuses a snapshot the run does not have
    dataset = Path(record["dataset"]["folder"])
    if not (dataset / "manifest.json").is_file():
        raise RunError(f"the snapshot is scored on the run's dataset, which is gone from {dataset}")
    loss, reconstruction, kl = validation_losses(model, config, dataset)
    position = {"images_seen": images_seen, "epoch": images_seen // max(split_size(dataset), 1)}
    losses = {
        "final_train": None,
        "final_validation": loss,
        "final_validation_reconstruction": reconstruction,
        "final_validation_kl": kl,
    }
    return model, record, position, losses


def _dataset_entry(dataset: dict[str, Any]) -> dict[str, Any]:
    """The sidecar's ``dataset``: the collection's settings, sizes, splits and sensor."""
    collection = dataset["collection"]
    return {
        **{key: collection.get(key) for key in COLLECTION_ENTRIES if key in collection},
        "num_scans": dataset["num_scans"],
        "split_rooms": dataset["splits"],
        "lidar": dataset["lidar"],
    }


def _training_entry(record: dict[str, Any], position: dict[str, Any]) -> dict[str, Any]:
    """The sidecar's ``training``: the budget spent, the settings, and what ran: the run's own
    precision and the machines that trained it (as its ``config.json`` records them; ``None``
    for runs made before it recorded them), and the machine that exported it."""
    training = record["training"]
    return {
        "images_seen": int(position["images_seen"]),
        "epochs_completed": int(position["epoch"]),
        "batch_size": training["batch_size"],
        "learning_rate": training["learning_rate"],
        "precision": training["precision"],
        "seed": training["seed"],
        "init_from": training.get("init_from"),
        "small_object_weight": training.get("small_object_weight", 1.0),
        "base_rate_bias": training.get("base_rate_bias", False),
        "soft_target_px": training.get("soft_target_px", 0.0),
        "focal_gamma": training.get("focal_gamma", 0.0),
        "kl_warmup_images": training.get("kl_warmup_images", 0),
        "decoder_only": training.get("decoder_only", False),
        "machines": record.get(MACHINES),
        "exported_on": machine_record(),
    }
