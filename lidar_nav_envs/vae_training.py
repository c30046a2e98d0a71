"""Training the VAEs on a collected dataset: seeded, resumable, fast on the CPU.

A run lives in a folder::

    config.json       # the TrainingConfig and the dataset it used
    checkpoint.pt     # model, optimiser, position (epoch, batch), images seen; atomic
    log.csv           # one row per epoch: losses (train, validation), images/s

Determinism: the model is initialised from ``seed``; epoch ``e`` visits the training scans in
the permutation drawn from ``(seed, e)``; batch ``b`` of epoch ``e`` draws its latent noise from a
generator seeded with ``(seed, e, b)``. A checkpoint stores the position, so ``resume=True``
continues the same sequence of batches: a resumed run ends with the same weights as an
uninterrupted one (on the same machine and thread count).

Speed on the CPU (see ``speed/vae_training_speed.py``): bf16 autocast (AMX kernels where the
CPU has them; losses in float32), channels-last memory format for the image VAE, transparent
huge pages for torch's allocator (``THP_MEM_ALLOC_ENABLE=1``, which must be set before torch is
imported), jemalloc keeping freed memory (the ``lidar-nav`` command sets both, restarting itself
once with jemalloc preloaded where it is installed) and the image VAE's lean layers (see
:class:`~lidar_nav_envs.models.ImageVAE`). Images are drawn from the stored ranges per batch
(under 1 ms for 64 scans), which is negligible next to a training step.
"""

from __future__ import annotations

import io
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np

from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.datasets import ScanDataset, load_split, read_manifest
from lidar_nav_envs.io import atomic_write, read_csv_rows, write_csv_rows, write_json

ModelKind = Literal["image", "raw"]
MODEL_KINDS: tuple[ModelKind, ...] = ("image", "raw")
PRECISIONS = ("fp32", "bf16")
LOG_COLUMNS = (
    "epoch",
    "images_seen",
    "train_loss",
    "train_reconstruction",
    "train_kl",
    "validation_loss",
    "validation_reconstruction",
    "validation_kl",
    "images_per_s",
)


BUDGET_FIELDS = ("epochs", "max_images", "snapshot_every_images")
"""Fields a resumed run may change: it then trains on to the new budget."""

SNAPSHOT_FOLDER = "snapshots"
"""Sub-folder of a run holding the weights kept every ``snapshot_every_images`` images."""


@dataclass(frozen=True)
class TrainingConfig:
    """A VAE training run.

    Attributes:
        model: ``"image"`` (the paper's occupancy-image VAE) or ``"raw"`` (the raw-range VAE).
        latent_dim: ``k`` (the paper: 16 for simple and real rooms, 32 for cluttered ones).
        beta: KL weight of the ELBO (1 = plain VAE; the paper's beta-VAE used 3).
        epochs: passes over the training split.
        max_images: stop after this many training images (``None``: all epochs).
        batch_size: images per optimiser step.
        learning_rate: Adam's step size.
        seed: initialisation, data order and latent noise.
        precision: ``"bf16"`` (autocast, the fast CPU path) or ``"fp32"``.
        channels_last: channels-last memory format for the image VAE.
        validation_scans: at most this many validation scans are scored per epoch.
        checkpoint_every: also checkpoint every this many batches within an epoch.
        init_from: start from these weights instead of a fresh initialisation: a bundled
            model's name (``lidar-nav models``) or a run folder of this trainer; the
            architecture and its parameters must match (the optimiser starts fresh).
        small_object_weight: factor on the likelihood terms of small foreground objects
            (the beams, or the image pixels drawn by the beams, that
            :func:`~lidar_nav_envs.scan_segments.small_object_beams` marks: poles and boxes in
            front of walls); 1 is the paper's ELBO. Above 1, a *weighted* ELBO that lets the
            few beams or pixels of a pole count against the hundreds of a wall (a deviation
            from the paper, named in the bundled model). Validation losses are always the
            paper's unweighted ELBO, so runs stay comparable.
        snapshot_every_images: also keep the weights every this many training images, as
            ``snapshots/images-<n>.safetensors`` in the run folder (``None``: no snapshots), so
            that metrics can be traced over training (``lidar-nav bench-encoders`` takes a
            snapshot through ``snapshot_model``).
    """

    model: ModelKind = "image"
    latent_dim: int = 16
    beta: float = 1.0
    epochs: int = 10
    max_images: int | None = None
    batch_size: int = 32
    learning_rate: float = 1e-3
    seed: int = 0
    precision: str = "bf16"
    channels_last: bool = True
    validation_scans: int = 2000
    checkpoint_every: int = 200
    init_from: str | None = None
    small_object_weight: float = 1.0
    snapshot_every_images: int | None = None

    def __post_init__(self) -> None:
        name = type(self).__name__
        if self.model not in MODEL_KINDS:
            raise ValueError(f"{name}.model must be one of {MODEL_KINDS}, got {self.model!r}")
        if self.precision not in PRECISIONS:
            raise ValueError(
                f"{name}.precision must be one of {PRECISIONS}, got {self.precision!r}"
            )
        check_integer(name, "latent_dim", self.latent_dim, low=1, high=4096)
        check_number(name, "beta", self.beta, low=0.0, high=1e4)
        check_integer(name, "epochs", self.epochs, low=1, high=10**6)
        if self.max_images is not None:
            check_integer(name, "max_images", self.max_images, low=1, high=10**12)
        check_integer(name, "batch_size", self.batch_size, low=1, high=65536)
        check_number(
            name, "learning_rate", self.learning_rate, low=0.0, high=10.0, low_inclusive=False
        )
        check_integer(name, "seed", self.seed, low=0, high=2**63 - 1)
        check_integer(name, "validation_scans", self.validation_scans, low=1, high=10**9)
        check_integer(name, "checkpoint_every", self.checkpoint_every, low=1, high=10**9)
        if self.init_from is not None and (
            not isinstance(self.init_from, str) or not self.init_from
        ):
            raise ValueError(
                f"{name}.init_from must be a bundled model name or a run folder, got "
                f"{self.init_from!r}"
            )
        check_number(name, "small_object_weight", self.small_object_weight, low=0.0, high=1e6)
        if self.snapshot_every_images is not None:
            check_integer(
                name, "snapshot_every_images", self.snapshot_every_images, low=1, high=10**12
            )


@dataclass(frozen=True)
class TrainingResult:
    """What a finished (or stopped) run reports."""

    run_dir: Path
    images_seen: int
    epochs_done: int
    final_train_loss: float
    final_validation_loss: float
    images_per_second: float


class RunError(ValueError):
    """A run folder does not match the requested training (the message says how)."""


def build_for(config: TrainingConfig, lidar: dict[str, Any]):
    """The untrained model for ``config`` and the dataset's sensor."""
    from lidar_nav_envs.models import ImageVAE, RangeVAE

    if config.model == "image":
        return ImageVAE(latent_dim=config.latent_dim)
    return RangeVAE(
        latent_dim=config.latent_dim,
        num_beams=lidar["num_beams"],
        max_range=lidar["max_range"],
        full_circle=lidar["fov_deg"] >= 360.0,
    )


class _Inputs:
    """Turns scans (metres) into the model's input batch."""

    def __init__(self, config: TrainingConfig, dataset: ScanDataset) -> None:
        from lidar_nav_envs.preprocessing import ImageDrawer, OccupancyImageConfig

        self.kind = config.model
        self.channels_last = config.channels_last and config.model == "image"
        self.lidar = dataset.lidar_config()
        self.image_config = OccupancyImageConfig()
        self.draw = ImageDrawer(self.lidar, self.image_config)

    def weights(self, ranges: np.ndarray, weight: float):
        """Likelihood weights for a batch: ``weight`` on small-object beams or on the pixels
        they draw, 1 elsewhere (the model input's shape), or ``None`` for ``weight == 1``."""
        import torch

        from lidar_nav_envs.scan_segments import small_object_beams

        if weight == 1.0:
            return None
        small = small_object_beams(ranges, self.lidar)
        if self.kind == "raw":
            marked = small
        else:
            size = self.image_config.size
            marked = np.zeros((len(ranges), size, size), dtype=np.bool_)
            self.draw(np.where(small, ranges, 0.0).astype(np.float32), marked)
            marked = marked[:, None]
        batch = torch.from_numpy(np.where(marked, np.float32(weight), np.float32(1.0)))
        if self.channels_last:
            batch = batch.contiguous(memory_format=torch.channels_last)
        return batch

    def __call__(self, ranges: np.ndarray):
        import torch

        if self.kind == "raw":
            return torch.from_numpy(np.ascontiguousarray(ranges, dtype=np.float32))
        size = self.image_config.size
        images = np.zeros((len(ranges), size, size), dtype=np.bool_)
        self.draw(ranges, images)  # True = occupied: the Bernoulli targets are 0 or 1
        batch = torch.from_numpy(images).to(torch.float32)[:, None]
        if self.channels_last:
            batch = batch.contiguous(memory_format=torch.channels_last)
        return batch


def _generator(seed: int, *parts: int):
    import torch

    state = np.random.SeedSequence([seed, *parts]).generate_state(2, dtype=np.uint64)
    return torch.Generator().manual_seed(int(state[0] >> np.uint64(1)))


def _autocast(config: TrainingConfig):
    import torch

    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=config.precision == "bf16")


def evaluate(
    model, config: TrainingConfig, inputs: _Inputs, ranges: np.ndarray, batch_size: int = 64
) -> tuple[float, float, float]:
    """Mean loss, reconstruction and KL over ``ranges`` (eval mode, fixed latent noise)."""
    import torch

    from lidar_nav_envs.models import negative_elbo

    model.eval()
    totals = np.zeros(3)
    with torch.no_grad():
        for first in range(0, len(ranges), batch_size):
            part = ranges[first : first + batch_size]
            with _autocast(config):
                loss, parts = negative_elbo(
                    model,
                    inputs(part),
                    config.beta,
                    generator=_generator(config.seed, 2**32, first),
                )
            totals += len(part) * np.array(
                [loss.item(), parts.reconstruction.item(), parts.kl.item()]
            )
    model.train()
    mean = totals / max(len(ranges), 1)
    return float(mean[0]), float(mean[1]), float(mean[2])


def _save_checkpoint(
    path: Path, model, optimizer, position: dict[str, int], running: np.ndarray, count: int
) -> None:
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


def _load_initial_weights(model, init_from: str) -> None:
    """Load ``init_from`` (a bundled model name or a run folder) into ``model``, checked."""
    from lidar_nav_envs import pretrained

    if Path(init_from).is_dir():
        source, _, _ = trained_model(init_from)
        label = f"the run in {init_from}"
    elif init_from in pretrained.list_models():
        source = pretrained.load(init_from)
        label = f"the bundled model {init_from!r}"
    else:
        raise RunError(
            f"init_from={init_from!r} is neither a run folder nor a bundled model "
            f"(bundled: {', '.join(pretrained.list_models())})"
        )
    if (source.architecture, source.config()) != (model.architecture, model.config()):
        raise RunError(
            f"{label} is a {source.architecture} {source.config()}, but this run trains a "
            f"{model.architecture} {model.config()}: choose matching --model/--latent"
        )
    model.load_state_dict(source.state_dict())


def _snapshot_due(config: TrainingConfig, images_seen: int, batch: int) -> bool:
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

    model, _, _ = trained_model(run_dir)
    path = snapshot_path(run_dir, images_seen)
    if not path.exists():
        known = [n for n, _ in list_snapshots(run_dir)]
        raise RunError(f"{run_dir} has no snapshot after {images_seen} images (it has {known})")
    model.load_state_dict(load_file(path))
    return model.float().eval()


def load_checkpoint(path: Path) -> dict[str, Any]:
    """A checkpoint's contents, loaded without unpickling code (``weights_only=True``)."""
    import torch

    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # truncated, corrupted or foreign files
        raise RunError(
            f"{path} is not a readable checkpoint ({type(error).__name__}: {error}); "
            "delete it to restart the run"
        ) from error


def train_vae(
    config: TrainingConfig,
    dataset: str | os.PathLike,
    run_dir: str | os.PathLike,
    *,
    resume: bool = False,
    progress: Callable[[int, int], Any] | None = None,
) -> TrainingResult:
    """Train (or, with ``resume``, continue training) a VAE; returns the run's figures.

    Args:
        config: what to train.
        dataset: a folder made by :func:`lidar_nav_envs.datasets.collect` (train and validation
            splits are used).
        run_dir: where the run lives; must be new or empty unless ``resume``.
        resume: continue the run in ``run_dir`` from its checkpoint (same config and dataset).
        progress: ``progress(total_batches, done_batches)`` returns an object with
            ``update(n)``, ``set_postfix(**values)`` and ``close()`` (e.g. a tqdm bar).
    """
    import torch

    from lidar_nav_envs.models import negative_elbo

    run_dir = Path(run_dir)
    manifest = read_manifest(dataset)
    record = {
        "training": asdict(config),
        "dataset": {
            "folder": str(Path(dataset).resolve()),
            "collection": manifest["collection"],
            "num_scans": manifest.get("num_scans"),
            "lidar": manifest["lidar"],
            "splits": {k: len(v) for k, v in manifest["splits"].items()},
        },
    }
    checkpoint_path = run_dir / "checkpoint.pt"
    config_path = run_dir / "config.json"
    if resume:
        if not config_path.exists():
            raise RunError(f"nothing to resume in {run_dir}: no config.json")
        recorded = json.loads(config_path.read_text())
        wanted = json.loads(json.dumps(record["training"]))
        fixed = {k: v for k, v in wanted.items() if k not in BUDGET_FIELDS}
        was = {k: v for k, v in recorded["training"].items() if k not in BUDGET_FIELDS}
        if fixed != was or recorded["dataset"]["collection"] != record["dataset"]["collection"]:
            raise RunError(
                f"{run_dir} holds a run with another configuration or dataset (only the budget, "
                f"{BUDGET_FIELDS}, may change on resume); recorded: {recorded['training']}"
            )
    elif run_dir.exists() and any(run_dir.iterdir()):
        raise RunError(
            f"{run_dir} is not empty: pass resume=True (--resume) to continue that "
            "run, or choose a new folder"
        )
    torch.manual_seed(config.seed)
    model = build_for(config, manifest["lidar"])
    if config.init_from is not None:  # checked before the run folder is made
        _load_initial_weights(model, config.init_from)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json(config_path, record)

    train = load_split(dataset, "train")
    validation = load_split(dataset, "validation")
    val_ranges = validation.ranges[
        np.random.default_rng([config.seed, 7]).permutation(len(validation))[
            : config.validation_scans
        ]
    ]
    inputs = _Inputs(config, train)
    if inputs.channels_last:
        model = model.to(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    position = {"epoch": 0, "batch": 0, "images_seen": 0}
    # Sums of (loss, reconstruction, KL) x batch size over the current epoch so far; they are
    # checkpointed so that a resumed epoch logs the same means as an uninterrupted one.
    running_state = {"sums": [0.0, 0.0, 0.0], "count": 0}
    rows = read_csv_rows(run_dir / "log.csv") if resume else []
    if resume and checkpoint_path.exists():
        state = load_checkpoint(checkpoint_path)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        position = {k: int(v) for k, v in state["position"].items()}
        rows = [r for r in rows if int(r["epoch"]) < position["epoch"]]
        running_state = state.get("running", running_state)

    n = len(train)
    batches_per_epoch = math.ceil(n / config.batch_size)
    budget = config.max_images if config.max_images is not None else math.inf
    total_batches = config.epochs * batches_per_epoch
    if config.max_images is not None:
        total_batches = min(total_batches, math.ceil(config.max_images / config.batch_size))
    done_batches = position["epoch"] * batches_per_epoch + position["batch"]
    bar = progress(total_batches, done_batches) if progress else None
    model.train()
    started = time.perf_counter()
    images_this_session = 0
    running = np.array(running_state["sums"], dtype=np.float64)
    running_count = int(running_state["count"])
    last_val = (math.nan, math.nan, math.nan)
    try:
        while position["epoch"] < config.epochs and position["images_seen"] < budget:
            epoch = position["epoch"]
            order = np.random.default_rng([config.seed, epoch]).permutation(n)
            epoch_started = time.perf_counter()
            epoch_images = 0
            for b in range(position["batch"], batches_per_epoch):
                if position["images_seen"] >= budget:
                    break
                index = np.sort(order[b * config.batch_size : (b + 1) * config.batch_size])
                x = inputs(train.ranges[index])
                weights = inputs.weights(train.ranges[index], config.small_object_weight)
                with _autocast(config):
                    loss, parts = negative_elbo(
                        model,
                        x,
                        config.beta,
                        generator=_generator(config.seed, epoch, b),
                        weights=weights,
                    )
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                values = np.array([loss.item(), parts.reconstruction.item(), parts.kl.item()])
                if not np.all(np.isfinite(values)):
                    raise FloatingPointError(
                        f"the loss became {values[0]} at epoch {epoch}, "
                        f"batch {b}; lower the learning rate"
                    )
                running += values * len(index)
                running_count += len(index)
                position["batch"] = b + 1
                position["images_seen"] += len(index)
                images_this_session += len(index)
                epoch_images += len(index)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(loss=f"{values[0]:.1f}", kl=f"{values[2]:.1f}")
                if _snapshot_due(config, position["images_seen"], len(index)):
                    save_snapshot(run_dir, model, position["images_seen"])
                if position["batch"] % config.checkpoint_every == 0:
                    _save_checkpoint(
                        checkpoint_path, model, optimizer, position, running, running_count
                    )
            epoch_finished = position["batch"] >= batches_per_epoch
            last_val = evaluate(model, config, inputs, val_ranges)
            train_mean = running / max(running_count, 1)
            elapsed = time.perf_counter() - epoch_started
            rows.append(
                {
                    "epoch": epoch,
                    "images_seen": position["images_seen"],
                    "train_loss": f"{train_mean[0]:.4f}",
                    "train_reconstruction": f"{train_mean[1]:.4f}",
                    "train_kl": f"{train_mean[2]:.4f}",
                    "validation_loss": f"{last_val[0]:.4f}",
                    "validation_reconstruction": f"{last_val[1]:.4f}",
                    "validation_kl": f"{last_val[2]:.4f}",
                    "images_per_s": f"{epoch_images / max(elapsed, 1e-9):.2f}",
                }
            )
            running[:] = 0
            running_count = 0
            if epoch_finished:
                position = {"epoch": epoch + 1, "batch": 0, "images_seen": position["images_seen"]}
            _save_checkpoint(checkpoint_path, model, optimizer, position, running, running_count)
            write_csv_rows(run_dir / "log.csv", rows, LOG_COLUMNS)
            if bar is not None:
                bar.set_postfix(val_loss=f"{last_val[0]:.1f}")
            if not epoch_finished:
                break  # the image budget ran out within the epoch
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - started
    final_train = float(rows[-1]["train_loss"]) if rows else math.nan
    final_val = float(rows[-1]["validation_loss"]) if rows else math.nan
    return TrainingResult(
        run_dir=run_dir,
        images_seen=position["images_seen"],
        epochs_done=position["epoch"],
        final_train_loss=final_train,
        final_validation_loss=final_val,
        images_per_second=images_this_session / max(elapsed, 1e-9),
    )


def trained_model(run_dir: str | os.PathLike):
    """The model of a run folder, in eval mode, float32, contiguous memory format."""
    run_dir = Path(run_dir)
    record = json.loads((run_dir / "config.json").read_text())
    known = {f.name for f in fields(TrainingConfig)}
    config = TrainingConfig(
        **{
            k: (tuple(v) if isinstance(v, list) else v)
            for k, v in record["training"].items()
            if k in known
        }
    )
    model = build_for(config, record["dataset"]["lidar"])
    state = load_checkpoint(run_dir / "checkpoint.pt")
    model.load_state_dict(state["model"])
    return model.float().eval(), record, state["position"]


def export_pretrained(
    run_dir: str | os.PathLike,
    name: str,
    folder: str | os.PathLike,
    *,
    command: str = "",
    notes: str = "",
) -> Path:
    """Write a run's model as ``<name>.safetensors`` (float16) and ``<name>.json`` into
    ``folder`` (e.g. ``pretrained/``); returns the sidecar's path."""
    import hashlib
    import platform

    import torch
    from safetensors.torch import save as save_safetensors

    model, record, position = trained_model(run_dir)
    rows = read_csv_rows(Path(run_dir) / "log.csv")
    if not rows:
        raise RunError(f"{run_dir} has no finished epoch to export")
    state = {
        key: (value.to(torch.float16) if value.is_floating_point() else value).contiguous()
        for key, value in model.state_dict().items()
    }
    data = save_safetensors(state)
    folder = Path(folder)
    weights_path = folder / f"{name}.safetensors"
    with atomic_write(weights_path) as handle:
        handle.write(data)
    training = record["training"]
    collection = record["dataset"]["collection"]
    sidecar = {
        "name": name,
        "architecture": model.architecture,
        "params": model.config(),
        "input_kind": model.input_kind,
        "latent_dim": model.latent_dim,
        "beta": training["beta"],
        "dataset": {
            **{
                key: collection.get(key)
                for key in (
                    "env_id",
                    "source",
                    "rooms",
                    "trajectories_per_room",
                    "max_steps",
                    "block_scans",
                    "seed",
                )
                if key in collection
            },
            "num_scans": record["dataset"]["num_scans"],
            "split_rooms": record["dataset"]["splits"],
            "lidar": record["dataset"]["lidar"],
        },
        "training": {
            "images_seen": int(position["images_seen"]),
            "epochs_completed": int(position["epoch"]),
            "batch_size": training["batch_size"],
            "learning_rate": training["learning_rate"],
            "precision": training["precision"],
            "seed": training["seed"],
            "init_from": training.get("init_from"),
            "small_object_weight": training.get("small_object_weight", 1.0),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}",
        },
        "losses": {
            "final_train": float(rows[-1]["train_loss"]),
            "final_validation": float(rows[-1]["validation_loss"]),
            "final_validation_reconstruction": float(rows[-1]["validation_reconstruction"]),
            "final_validation_kl": float(rows[-1]["validation_kl"]),
            "unit": "nats per scan (negative ELBO)",
        },
        "weights": {
            "file": weights_path.name,
            "dtype": "float16",
            "bytes": len(data),
            "sha256": hashlib.sha256(data).hexdigest(),
        },
        "command": command,
        "notes": notes,
    }
    return write_json(folder / f"{name}.json", sidecar)
