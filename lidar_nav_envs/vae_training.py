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
import math
import os
import time
from collections.abc import Callable
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np

from lidar_nav_envs import seeds
from lidar_nav_envs._runtime import PRECISION_CHOICES, resolve_precision
from lidar_nav_envs._validation import check_integer, check_number, refuse_renamed
from lidar_nav_envs.datasets import ScanDataset, load_split, read_manifest
from lidar_nav_envs.io import atomic_write, read_csv_rows, write_csv_rows, write_json
from lidar_nav_envs.progress import Bar, BarFactory
from lidar_nav_envs.run_folder import RunFolderError, open_run_folder, read_record
from lidar_nav_envs.stopping import Stopped, StopRequest

ModelKind = Literal["image", "range"]
MODEL_KINDS: tuple[ModelKind, ...] = ("image", "range")
RENAMED_MODEL_KINDS: dict[str, ModelKind] = {"raw": "range"}
"""``model`` values used before 0.1.0 -> their names; an old one is refused with the new name."""
PRECISIONS = PRECISION_CHOICES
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

BASE_RATE_SCANS = 1000
"""Training scans whose images give the output base rate of ``TrainingConfig.base_rate_bias``."""

SNAPSHOT_FOLDER = "snapshots"
"""Sub-folder of a run holding the weights kept every ``snapshot_every_images`` images."""


@dataclass(frozen=True)
class TrainingConfig:
    """A VAE training run.

    Attributes:
        model: ``"image"`` (the paper's occupancy-image VAE) or ``"range"`` (the range VAE).
        latent_dim: ``k`` (the paper: 16 for simple and real rooms, 32 for cluttered ones).
        beta: KL weight of the ELBO (1 = plain VAE; the paper's beta-VAE used 3).
        epochs: passes over the training split.
        max_images: stop after this many training images (``None``: all epochs).
        batch_size: images per optimiser step.
        learning_rate: Adam's step size.
        seed: initialisation, data order and latent noise.
        precision: ``"auto"`` (bf16 where the CPU computes it natively, else fp32), ``"bf16"``
            (autocast, the fast path on CPUs with AMX; emulated and 3-30x slower elsewhere) or
            ``"fp32"``.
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
        base_rate_bias: start the image decoder's output bias at the logit of the training
            images' mean occupancy (:meth:`~lidar_nav_envs.models.ImageVAE.set_output_base_rate`)
            instead of torch's default near 0 (p = 0.5 for every pixel of an image that is
            about 99 % free); the architecture and the loss are the paper's. Image VAE only,
            for a fresh initialisation (not with ``init_from``).
        soft_target_px: image VAE: the likelihood's target is
            :func:`~lidar_nav_envs.models.vae.soft_occupancy` of the image with this sigma in
            pixels (1 on occupied pixels, ``exp(-d^2 / (2 sigma^2))`` at ``d`` pixels from the
            nearest one), so a drawing a few pixels off still earns likelihood; the small-object
            weights spread the same way (``1 + (w - 1) * soft``). The encoder sees the binary
            image; validation losses stay the paper's. 0: the paper's binary target.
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
    precision: str = "auto"
    channels_last: bool = True
    validation_scans: int = 2000
    checkpoint_every: int = 200
    init_from: str | None = None
    small_object_weight: float = 1.0
    base_rate_bias: bool = False
    soft_target_px: float = 0.0
    snapshot_every_images: int | None = None

    def __post_init__(self) -> None:
        name = type(self).__name__
        refuse_renamed(f"{name}.model", self.model, RENAMED_MODEL_KINDS)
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
        if not isinstance(self.base_rate_bias, bool):
            raise ValueError(f"{name}.base_rate_bias must be a bool, got {self.base_rate_bias!r}")
        if self.base_rate_bias and self.model != "image":
            raise ValueError(
                f"{name}.base_rate_bias initialises the image VAE's Bernoulli output; the "
                f"{self.model!r} model has none"
            )
        if self.base_rate_bias and self.init_from is not None:
            raise ValueError(
                f"{name}.base_rate_bias initialises a fresh decoder; init_from={self.init_from!r} "
                "brings trained weights (drop one of the two)"
            )
        check_number(name, "soft_target_px", self.soft_target_px, low=0.0, high=64.0)
        if self.soft_target_px and self.model != "image":
            raise ValueError(
                f"{name}.soft_target_px softens the image VAE's binary target; the "
                f"{self.model!r} model has none"
            )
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

    def weights(self, ranges: np.ndarray, weight: float, soft_target_px: float = 0.0):
        """Likelihood weights for a batch: ``weight`` on small-object beams or on the pixels
        they draw, 1 elsewhere (the model input's shape), or ``None`` for ``weight == 1``.
        With ``soft_target_px``, the pixels' weights spread as their soft target does
        (``1 + (weight - 1) * soft``)."""
        import torch

        from lidar_nav_envs.scan_segments import small_object_beams

        if weight == 1.0:
            return None
        small = small_object_beams(ranges, self.lidar)
        if self.kind == "range":
            return torch.from_numpy(np.where(small, np.float32(weight), np.float32(1.0)))
        size = self.image_config.size
        marked = np.zeros((len(ranges), size, size), dtype=np.bool_)
        self.draw(np.where(small, ranges, 0.0).astype(np.float32), marked)
        batch = self._soft(torch.from_numpy(marked)[:, None], soft_target_px)
        return 1.0 + (weight - 1.0) * batch

    def target(self, images, soft_target_px: float):
        """The likelihood's target for an input batch: ``None`` (the input itself) at 0, else
        its :func:`~lidar_nav_envs.models.vae.soft_occupancy`."""
        return None if soft_target_px == 0.0 else self._soft(images, soft_target_px)

    def _soft(self, images, soft_target_px: float):
        import torch

        from lidar_nav_envs.models.vae import soft_occupancy

        batch = soft_occupancy(images, soft_target_px)
        if self.channels_last:
            batch = batch.contiguous(memory_format=torch.channels_last)
        return batch

    def base_rate(self, ranges: np.ndarray) -> float:
        """Mean occupancy of the images of ``ranges`` (image inputs): the fraction of occupied
        pixels, clipped to [1e-6, 1 - 1e-6]."""
        chunks = range(0, len(ranges), 100)  # 0.4 MB of float32 per image: 100 at a time
        occupied = sum(self(ranges[start : start + 100]).sum().item() for start in chunks)
        size = self.image_config.size
        return float(np.clip(occupied / (len(ranges) * size * size), 1e-6, 1.0 - 1e-6))

    def __call__(self, ranges: np.ndarray):
        import torch

        if self.kind == "range":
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

    bf16 = resolve_precision(config.precision) == "bf16"
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16)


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
    else:
        refuse_renamed("init_from", init_from, pretrained.RENAMED_MODELS)
        if init_from not in pretrained.list_models():
            raise RunError(
                f"init_from={init_from!r} is neither a run folder nor a bundled model "
                f"(bundled: {', '.join(pretrained.list_models())})"
            )
        source = pretrained.load(init_from)
        label = f"the bundled model {init_from!r}"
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

    model, _ = _untrained_model(run_dir)
    path = snapshot_path(run_dir, images_seen)
    if not path.exists():
        known = [n for n, _ in list_snapshots(run_dir)]
        raise RunError(f"{run_dir} has no snapshot after {images_seen} images (it has {known})")
    model.load_state_dict(load_file(path))
    return model.float().eval()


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


def train_vae(
    config: TrainingConfig,
    dataset: str | os.PathLike,
    run_dir: str | os.PathLike,
    *,
    resume: bool = False,
    progress: BarFactory | None = None,
    on_checkpoint: Callable[[], None] | None = None,
    stop: StopRequest | None = None,
) -> TrainingResult:
    """Train (or, with ``resume``, continue training) a VAE; returns the run's figures.

    Args:
        config: what to train.
        dataset: a folder made by :func:`lidar_nav_envs.datasets.collect` (train and validation
            splits are used).
        run_dir: where the run lives; must be new or empty unless ``resume``.
        resume: continue the run in ``run_dir`` from its checkpoint (same config and dataset;
            only the budget, :data:`BUDGET_FIELDS`, may change).
        progress: ``progress(total_batches, done_batches)`` returns an object with
            ``update(n)``, ``set_postfix(**values)`` and ``close()`` (e.g.
            :func:`lidar_nav_envs.progress.bar_factory`).
        on_checkpoint: called after every checkpoint, when the run folder is a consistent
            state to resume from (e.g. to upload it: :meth:`lidar_nav_envs.storage.Workspace.save`).
        stop: checked after every batch; once its ``signal`` is set (by
            :func:`lidar_nav_envs.stopping.stop_on_signals`), the run checkpoints and raises
            :class:`~lidar_nav_envs.stopping.Stopped`; ``resume`` continues it from there.
    """
    import torch

    manifest = read_manifest(dataset)
    torch.manual_seed(config.seed)
    model = build_for(config, manifest["lidar"])
    if config.init_from is not None:  # checked before the run folder is made
        _load_initial_weights(model, config.init_from)
    run_dir = open_run_folder(
        run_dir,
        _run_record(config, dataset, manifest),
        resume=resume,
        identity=_run_identity,
        may_change=BUDGET_FIELDS,
        error=RunError,
    )
    session = _TrainingSession.start(config, dataset, run_dir, model, resume=resume)
    session.on_checkpoint = on_checkpoint
    session.stop = stop
    session.run(progress)
    return session.result()


def _validation_subset(config: TrainingConfig, validation: ScanDataset) -> np.ndarray:
    """The validation scans scored after every epoch (a seeded subset of the split)."""
    rng = seeds.stream(config.seed, seeds.VALIDATION_SUBSET)
    return validation.ranges[rng.permutation(len(validation))[: config.validation_scans]]


@dataclass
class _Position:
    """Where a run stands: the next batch, the images seen, and the current epoch's loss sums.

    ``sums`` holds (loss, reconstruction, KL) x batch size over the epoch so far, ``count`` the
    images they cover; both are checkpointed so that a resumed epoch logs the same means as an
    uninterrupted one.
    """

    epoch: int = 0
    batch: int = 0
    images_seen: int = 0
    sums: np.ndarray = field(default_factory=lambda: np.zeros(3, dtype=np.float64))
    count: int = 0

    def counters(self) -> dict[str, int]:
        """The checkpoint's ``position`` entry."""
        return {"epoch": self.epoch, "batch": self.batch, "images_seen": self.images_seen}

    @classmethod
    def from_checkpoint(cls, state: dict[str, Any]) -> _Position:
        position = {k: int(v) for k, v in state["position"].items()}
        running = state.get("running", {"sums": [0.0, 0.0, 0.0], "count": 0})
        return cls(
            epoch=position["epoch"],
            batch=position["batch"],
            images_seen=position["images_seen"],
            sums=np.array(running["sums"], dtype=np.float64),
            count=int(running["count"]),
        )


@dataclass
class _TrainingSession:
    """One session of a VAE run: epochs of batches, validation, checkpoints, the log."""

    config: TrainingConfig
    run_dir: Path
    model: Any
    optimizer: Any
    inputs: _Inputs
    train: ScanDataset
    validation: np.ndarray
    position: _Position
    rows: list[dict[str, Any]]
    bar: Bar | None = None
    on_checkpoint: Callable[[], None] | None = None
    stop: StopRequest | None = None
    images_this_session: int = 0
    started_at: float = field(default_factory=time.perf_counter)

    @classmethod
    def start(
        cls,
        config: TrainingConfig,
        dataset: str | os.PathLike,
        run_dir: Path,
        model,
        *,
        resume: bool,
    ) -> _TrainingSession:
        """Load the splits, set up the optimiser, and restore the checkpoint when resuming."""
        import torch

        train = load_split(dataset, "train")
        inputs = _Inputs(config, train)
        if inputs.channels_last:
            model = model.to(memory_format=torch.channels_last)
        optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
        position = _Position()
        rows = read_csv_rows(run_dir / "log.csv") if resume else []
        checkpoint = run_dir / "checkpoint.pt"
        if resume and checkpoint.exists():
            state = load_checkpoint(checkpoint)
            model.load_state_dict(state["model"])
            optimizer.load_state_dict(state["optimizer"])
            position = _Position.from_checkpoint(state)
            rows = [r for r in rows if int(r["epoch"]) < position.epoch]
        elif config.base_rate_bias:
            sample = seeds.stream(config.seed, seeds.BASE_RATE_SAMPLE).permutation(len(train))
            model.set_output_base_rate(inputs.base_rate(train.ranges[sample[:BASE_RATE_SCANS]]))
        return cls(
            config=config,
            run_dir=run_dir,
            model=model,
            optimizer=optimizer,
            inputs=inputs,
            train=train,
            validation=_validation_subset(config, load_split(dataset, "validation")),
            position=position,
            rows=rows,
        )

    @property
    def batches_per_epoch(self) -> int:
        return math.ceil(len(self.train) / self.config.batch_size)

    @property
    def image_budget(self) -> float:
        return self.config.max_images if self.config.max_images is not None else math.inf

    def total_batches(self) -> int:
        """Batches of the whole run (all epochs, or up to the image budget)."""
        total = self.config.epochs * self.batches_per_epoch
        if self.config.max_images is not None:
            total = min(total, math.ceil(self.config.max_images / self.config.batch_size))
        return total

    def run(self, progress: BarFactory | None) -> None:
        """Train epoch after epoch until the epochs or the image budget run out."""
        done = self.position.epoch * self.batches_per_epoch + self.position.batch
        self.bar = progress(self.total_batches(), done) if progress else None
        self.model.train()
        self.started_at = time.perf_counter()
        try:
            while (
                self.position.epoch < self.config.epochs
                and self.position.images_seen < self.image_budget
            ):
                epoch_started, epoch_images = time.perf_counter(), self.position.images_seen
                finished = self.train_epoch()
                self.end_epoch(finished, epoch_started, self.position.images_seen - epoch_images)
                if not finished:
                    break  # the image budget ran out within the epoch
        finally:
            if self.bar is not None:
                self.bar.close()

    def train_epoch(self) -> bool:
        """The current epoch's remaining batches; whether the epoch was finished."""
        config, position = self.config, self.position
        order = np.random.default_rng([config.seed, position.epoch]).permutation(len(self.train))
        for b in range(position.batch, self.batches_per_epoch):
            if position.images_seen >= self.image_budget:
                break
            index = np.sort(order[b * config.batch_size : (b + 1) * config.batch_size])
            self.train_batch(b, index)
            if self.stop is not None and self.stop.signal is not None:
                self.checkpoint()
                raise Stopped(
                    f"stopped by {self.stop.name} after {position.images_seen:,} images (epoch "
                    f"{position.epoch}, batch {position.batch}); checkpoint written: the same "
                    "command with --resume continues the run",
                    self.stop.signal,
                )
        return position.batch >= self.batches_per_epoch

    def train_batch(self, b: int, index: np.ndarray) -> None:
        """One optimiser step on the scans ``index`` (batch ``b`` of the current epoch)."""
        from lidar_nav_envs.models import negative_elbo

        config, position = self.config, self.position
        scans = self.train.ranges[index]
        images = self.inputs(scans)
        with _autocast(config):
            loss, parts = negative_elbo(
                self.model,
                images,
                config.beta,
                generator=_generator(config.seed, position.epoch, b),
                weights=self.inputs.weights(
                    scans, config.small_object_weight, config.soft_target_px
                ),
                target=self.inputs.target(images, config.soft_target_px),
            )
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        values = np.array([loss.item(), parts.reconstruction.item(), parts.kl.item()])
        if not np.all(np.isfinite(values)):
            raise FloatingPointError(
                f"the loss became {values[0]} at epoch {position.epoch}, batch {b}; lower the "
                "learning rate"
            )
        position.sums += values * len(index)
        position.count += len(index)
        position.batch = b + 1
        position.images_seen += len(index)
        self.images_this_session += len(index)
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(loss=f"{values[0]:.1f}", kl=f"{values[2]:.1f}")
        if _snapshot_due(config, position.images_seen, len(index)):
            save_snapshot(self.run_dir, self.model, position.images_seen)
        if position.batch % config.checkpoint_every == 0:
            self.checkpoint()

    def end_epoch(self, finished: bool, started: float, images: int) -> None:
        """Score the validation scans, log the epoch, move to the next one, checkpoint.

        The log is written before the checkpoint: a run stopped between the two resumes from
        the previous checkpoint, which drops the new log row and logs the epoch again."""
        position = self.position
        validation = evaluate(self.model, self.config, self.inputs, self.validation)
        train = position.sums / max(position.count, 1)
        self.rows.append(
            {
                "epoch": position.epoch,
                "images_seen": position.images_seen,
                "train_loss": f"{train[0]:.4f}",
                "train_reconstruction": f"{train[1]:.4f}",
                "train_kl": f"{train[2]:.4f}",
                "validation_loss": f"{validation[0]:.4f}",
                "validation_reconstruction": f"{validation[1]:.4f}",
                "validation_kl": f"{validation[2]:.4f}",
                "images_per_s": f"{images / max(time.perf_counter() - started, 1e-9):.2f}",
            }
        )
        position.sums[:] = 0
        position.count = 0
        if finished:
            position.epoch += 1
            position.batch = 0
        write_csv_rows(self.run_dir / "log.csv", self.rows, LOG_COLUMNS)
        self.checkpoint()
        if self.bar is not None:
            self.bar.set_postfix(val_loss=f"{validation[0]:.1f}")

    def checkpoint(self) -> None:
        position = self.position
        _save_checkpoint(
            self.run_dir / "checkpoint.pt",
            self.model,
            self.optimizer,
            position.counters(),
            position.sums,
            position.count,
        )
        if self.on_checkpoint is not None:
            self.on_checkpoint()

    def result(self) -> TrainingResult:
        rows = self.rows
        return TrainingResult(
            run_dir=self.run_dir,
            images_seen=self.position.images_seen,
            epochs_done=self.position.epoch,
            final_train_loss=float(rows[-1]["train_loss"]) if rows else math.nan,
            final_validation_loss=float(rows[-1]["validation_loss"]) if rows else math.nan,
            images_per_second=self.images_this_session
            / max(time.perf_counter() - self.started_at, 1e-9),
        )


def _untrained_model(run_dir: str | os.PathLike):
    """A run folder's architecture, freshly initialised, and its ``config.json`` record."""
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
    config = TrainingConfig(
        **{
            k: (tuple(v) if isinstance(v, list) else v)
            for k, v in _upgraded_training(record["training"]).items()
            if k in known
        }
    )
    return build_for(config, record["dataset"]["lidar"]), record


def trained_model(run_dir: str | os.PathLike):
    """The model of a run folder, in eval mode, float32, contiguous memory format."""
    model, record = _untrained_model(run_dir)
    state = load_checkpoint(Path(run_dir) / "checkpoint.pt")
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
            "precision": resolve_precision(training["precision"]),
            "seed": training["seed"],
            "init_from": training.get("init_from"),
            "small_object_weight": training.get("small_object_weight", 1.0),
            "base_rate_bias": training.get("base_rate_bias", False),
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
