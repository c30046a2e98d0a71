"""A VAE run folder's files: ``config.json`` (the configuration and the dataset; opening or
resuming the folder), ``checkpoint.pt``, the snapshots kept every ``snapshot_every_images``
images, and the models read back from them (a run's trained model, a snapshot's, the weights a
run starts from with ``init_from``).

torch and safetensors are imported only inside the functions that use them.
"""

from __future__ import annotations

import io
import os
from dataclasses import MISSING, asdict, fields
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs._runtime import RETIRED_PRECISION, RETIRED_PRECISION_RECORD, machine_record
from lidar_nav_envs._validation import refuse_renamed
from lidar_nav_envs.io import atomic_write
from lidar_nav_envs.run_folder import RunFolderError, open_run_folder, read_record
from lidar_nav_envs.vae_training.config import BUDGET_FIELDS, TrainingConfig, build_for

SNAPSHOT_FOLDER = "snapshots"
"""Sub-folder of a run holding the weights kept every ``snapshot_every_images`` images."""


class RunError(RunFolderError):
    """A run folder does not match the requested training (the message says how)."""


def _upgraded_training(training: dict[str, Any]) -> dict[str, Any]:
    """A recorded :class:`TrainingConfig` with the defaults of fields added since it was
    recorded (the run trained with them)."""
    defaults = {f.name: f.default for f in fields(TrainingConfig) if f.default is not MISSING}
    return {**defaults, **training}


def _run_identity(record: dict[str, Any]) -> dict[str, Any]:
    """What must match to resume a run: the configuration (budget aside) and the collection."""
    return {**_upgraded_training(record["training"]), "dataset": record["dataset"]["collection"]}


def _run_record(config: TrainingConfig, dataset: str | os.PathLike, manifest: dict) -> dict:
    """A run's ``config.json``: the configuration and the dataset it trains on."""
    return {
        "training": asdict(config),
        "dataset": {
            "folder": str(Path(dataset).resolve()),
            "collection": manifest["collection"],
            "num_scans": manifest.get("num_scans"),
            "lidar": manifest["lidar"],
            "splits": {k: len(v) for k, v in manifest["splits"].items()},
        },
    }


def open_run(
    config: TrainingConfig,
    dataset: str | os.PathLike,
    manifest: dict,
    run_dir: str | os.PathLike,
    *,
    resume: bool,
) -> Path:
    """Open ``run_dir`` for a new run of ``config`` on ``dataset``, or resume the run it holds
    (same configuration and collection; only :data:`BUDGET_FIELDS` may change); its
    ``config.json`` lists what ran under ``machines`` (the precision, threads, numba, CPU)."""
    return open_run_folder(
        run_dir,
        _run_record(config, dataset, manifest),
        resume=resume,
        identity=_run_identity,
        may_change=BUDGET_FIELDS,
        error=RunError,
        machine=machine_record(precision=config.precision),
    )


def save_checkpoint(
    path: Path, model, optimizer, position: dict[str, int], running: np.ndarray, count: int
) -> None:
    """Write a checkpoint atomically: model, optimiser, position and the epoch's loss sums."""
    import torch

    state = {
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "position": position,
        "running": {"sums": [float(v) for v in running], "count": int(count)},
    }
    buffer = io.BytesIO()
    torch.save(state, buffer)
    with atomic_write(path) as handle:
        handle.write(buffer.getvalue())


def load_checkpoint(path: Path) -> dict[str, Any]:
    """A checkpoint's contents, loaded without unpickling code (``weights_only=True``)."""
    import torch

    if not path.is_file():
        raise RunError(
            f"{path.parent} has no {path.name}: not a training run folder, or its run has not "
            "saved a checkpoint yet"
        )
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # truncated, corrupted or foreign files, pickled code
        first = (str(error).strip().splitlines() or [""])[0]
        raise RunError(
            f"{path} is not a readable checkpoint ({type(error).__name__}: {first}); "
            "delete it to restart the run"
        ) from error


def snapshot_due(config: TrainingConfig, images_seen: int, batch: int) -> bool:
    """Whether the batch that brought the count to ``images_seen`` crossed a snapshot mark."""
    every = config.snapshot_every_images
    return every is not None and images_seen // every > (images_seen - batch) // every


def snapshot_path(run_dir: str | os.PathLike, images_seen: int) -> Path:
    """Where the weights after ``images_seen`` training images are kept."""
    return Path(run_dir) / SNAPSHOT_FOLDER / f"images-{images_seen:010d}.safetensors"


def save_snapshot(run_dir: str | os.PathLike, model, images_seen: int) -> Path:
    """Keep the model's weights (float32 safetensors) after ``images_seen`` images."""
    from safetensors.torch import save as save_safetensors

    state = {
        key: value.detach().float().contiguous() if value.is_floating_point() else value
        for key, value in model.state_dict().items()
    }
    path = snapshot_path(run_dir, images_seen)
    with atomic_write(path) as handle:
        handle.write(save_safetensors(state))
    return path


def list_snapshots(run_dir: str | os.PathLike) -> list[tuple[int, Path]]:
    """``(images_seen, path)`` of every snapshot of a run, in training order."""
    folder = Path(run_dir) / SNAPSHOT_FOLDER
    found = []
    for path in folder.glob("images-*.safetensors") if folder.is_dir() else []:
        try:
            found.append((int(path.stem.split("-", 1)[1]), path))
        except ValueError:
            continue
    return sorted(found)


def snapshot_model(run_dir: str | os.PathLike, images_seen: int):
    """The run's model with the weights of its snapshot after ``images_seen`` images (eval)."""
    from safetensors.torch import load_file

    model, _ = _untrained_model(run_dir)
    path = snapshot_path(run_dir, images_seen)
    if not path.exists():
        known = [n for n, _ in list_snapshots(run_dir)]
        raise RunError(f"{run_dir} has no snapshot after {images_seen} images (it has {known})")
    model.load_state_dict(load_file(path))
    return model.float().eval()


def _untrained_model(run_dir: str | os.PathLike):
    """A run folder's architecture, freshly initialised, and its ``config.json`` record."""
    config, record = run_config(run_dir)
    return build_for(config, record["dataset"]["lidar"]), record


def run_config(run_dir: str | os.PathLike) -> tuple[TrainingConfig, dict[str, Any]]:
    """A run folder's :class:`TrainingConfig` and its whole ``config.json`` record."""
    run_dir = Path(run_dir)
    record_path = run_dir / "config.json"
    if not record_path.is_file():
        raise RunError(f"{run_dir} has no config.json: not a training run folder of train-vae")
    record = read_record(run_dir, error=RunError)
    if not isinstance(record.get("training"), dict) or not isinstance(record.get("dataset"), dict):
        raise RunError(
            f"{run_dir} is not a training run folder of train-vae: its config.json records no "
            "VAE training (an agent's run folder?)"
        )
    known = {f.name for f in fields(TrainingConfig)}
    training = _upgraded_training(record["training"])
    if training.get("precision") == RETIRED_PRECISION:
        raise RunError(f"{record_path} {RETIRED_PRECISION_RECORD}")
    config = TrainingConfig(
        **{k: (tuple(v) if isinstance(v, list) else v) for k, v in training.items() if k in known}
    )
    return config, record


def trained_model(run_dir: str | os.PathLike):
    """The model of a run folder, in eval mode, float32, contiguous memory format."""
    model, record = _untrained_model(run_dir)
    state = load_checkpoint(Path(run_dir) / "checkpoint.pt")
    model.load_state_dict(state["model"])
    return model.float().eval(), record, state["position"]


def load_initial_weights(model, init_from: str) -> None:
    """Load ``init_from`` (a run folder, a model exported by ``lidar-nav export-vae`` as
    ``FOLDER/NAME`` or ``FOLDER/NAME.json``, or a bundled model's name) into ``model``,
    checked."""
    from lidar_nav_envs import pretrained
    from lidar_nav_envs.encoders import load_model

    if Path(init_from).is_dir():
        source, _, _ = trained_model(init_from)
        label = f"the run in {init_from}"
    else:
        refuse_renamed("init_from", init_from, pretrained.RENAMED_MODELS)
        try:
            source = load_model(init_from)  # a bundled model's name or an export's FOLDER/NAME
        except KeyError:
            raise RunError(
                f"init_from={init_from!r} is neither a run folder, an exported model nor a "
                f"bundled model (bundled: {', '.join(pretrained.list_models())})"
            ) from None
        bundled = init_from in pretrained.list_models()
        label = f"the bundled model {init_from!r}" if bundled else f"the exported model {init_from}"
    if (source.architecture, source.config()) != (model.architecture, model.config()):
        raise RunError(
            f"{label} is a {source.architecture} {source.config()}, but this run trains a "
            f"{model.architecture} {model.config()}: choose matching --model/--latent"
        )
    model.load_state_dict(source.state_dict())
