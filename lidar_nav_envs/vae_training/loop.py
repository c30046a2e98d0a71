"""The training loop: :func:`train_vae` opens (or resumes) a run folder and runs epochs of seeded
batches, scoring the validation scans after each epoch, logging ``log.csv``, checkpointing and
keeping snapshots, until the epochs or the image budget run out.

torch is imported only when a run starts.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs import seeds
from lidar_nav_envs.datasets import ScanDataset, load_split, read_manifest
from lidar_nav_envs.io import read_csv_rows, write_csv_rows
from lidar_nav_envs.progress import Bar, BarFactory
from lidar_nav_envs.stopping import Stopped, StopRequest
from lidar_nav_envs.vae_training.batches import Inputs, autocast, evaluate, noise_generator
from lidar_nav_envs.vae_training.config import TrainingConfig, build_for, kl_weight
from lidar_nav_envs.vae_training.run_folder import (
    load_checkpoint,
    load_initial_weights,
    open_run,
    save_checkpoint,
    save_snapshot,
    snapshot_due,
)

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


BASE_RATE_SCANS = 1000
"""Training scans whose images give the output base rate of ``TrainingConfig.base_rate_bias``."""


@dataclass(frozen=True)
class TrainingResult:
    """What a finished (or stopped) run reports."""

    run_dir: Path
    images_seen: int
    epochs_done: int
    final_train_loss: float
    final_validation_loss: float
    images_per_second: float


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
        load_initial_weights(model, config.init_from)
    run_dir = open_run(config, dataset, manifest, run_dir, resume=resume)
    session = _VAETraining.start(config, dataset, run_dir, model, resume=resume)
    session.on_checkpoint = on_checkpoint
    session.stop = stop
    session.run(progress)
    return session.result()


def _trained_parameters(model, config: TrainingConfig) -> list:
    """What the optimiser trains: every parameter, or with ``decoder_only`` all but the
    encoder's (which are frozen: no gradient flows into them)."""
    if not config.decoder_only:
        return list(model.parameters())
    for parameter in model.encoder.parameters():
        parameter.requires_grad_(False)
    return [p for name, p in model.named_parameters() if not name.startswith("encoder.")]


def validation_losses(model, config: TrainingConfig, dataset: str | os.PathLike):
    """``(loss, reconstruction, kl)`` of ``model``: the paper's negative ELBO and its parts
    (nats per scan, unweighted) on the validation scans that a run of ``config`` on
    ``dataset`` scores after every epoch."""
    import torch

    validation = load_split(dataset, "validation")
    inputs = Inputs(config, validation)
    if inputs.channels_last:  # as the run scored it (and faster on the CPU)
        model.to(memory_format=torch.channels_last)
    try:
        return evaluate(model, config, inputs, _validation_subset(config, validation))
    finally:
        model.to(memory_format=torch.contiguous_format)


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
class _VAETraining:
    """One session of a VAE run: epochs of batches, validation, checkpoints, the log."""

    config: TrainingConfig
    run_dir: Path
    model: Any
    optimizer: Any
    inputs: Inputs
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
    ) -> _VAETraining:
        """Load the splits, set up the optimiser, and restore the checkpoint when resuming."""
        import torch

        train = load_split(dataset, "train")
        inputs = Inputs(config, train)
        if inputs.channels_last:
            model = model.to(memory_format=torch.channels_last)
        optimizer = torch.optim.Adam(_trained_parameters(model, config), lr=config.learning_rate)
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
        self.train_mode()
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

    def train_mode(self) -> None:
        """The model in training mode; with ``decoder_only`` its encoder in eval mode (its
        batch-norm layers normalise with the statistics it was trained with, and keep them)."""
        self.model.train()
        if self.config.decoder_only:
            self.model.encoder.eval()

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
        with autocast(config):
            loss, parts = negative_elbo(
                self.model,
                images,
                kl_weight(config, position.images_seen),
                generator=noise_generator(config.seed, position.epoch, b),
                weights=self.inputs.weights(
                    scans, config.small_object_weight, config.soft_target_px
                ),
                target=self.inputs.target(images, config.soft_target_px),
                focal_gamma=config.focal_gamma,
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
        if snapshot_due(config, position.images_seen, len(index)):
            save_snapshot(self.run_dir, self.model, position.images_seen)
        if position.batch % config.checkpoint_every == 0:
            self.checkpoint()

    def end_epoch(self, finished: bool, started: float, images: int) -> None:
        """Score the validation scans, log the epoch, move to the next one, checkpoint.

        The log is written before the checkpoint: a run stopped between the two resumes from
        the previous checkpoint, which drops the new log row and logs the epoch again."""
        position = self.position
        validation = evaluate(self.model, self.config, self.inputs, self.validation)
        self.train_mode()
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
        save_checkpoint(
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
        log = self.run_dir / "log.csv"
        # a resumed run with nothing left to train reports its log's last losses
        rows = self.rows or (read_csv_rows(log) if log.is_file() else [])
        return TrainingResult(
            run_dir=self.run_dir,
            images_seen=self.position.images_seen,
            epochs_done=self.position.epoch,
            final_train_loss=float(rows[-1]["train_loss"]) if rows else math.nan,
            final_validation_loss=float(rows[-1]["validation_loss"]) if rows else math.nan,
            images_per_second=self.images_this_session
            / max(time.perf_counter() - self.started_at, 1e-9),
        )
