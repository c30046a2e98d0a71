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

The modules, in the order a run uses them:

- :mod:`~lidar_nav_envs.vae_training.config`: :class:`TrainingConfig` and :func:`build_for`;
- :mod:`~lidar_nav_envs.vae_training.batches`: scans -> input batches, latent noise, autocast,
  the validation score;
- :mod:`~lidar_nav_envs.vae_training.run_folder`: ``config.json``, ``checkpoint.pt``,
  snapshots, and the models read back from a run folder;
- :mod:`~lidar_nav_envs.vae_training.loop`: :func:`train_vae`, the epochs of batches;
- :mod:`~lidar_nav_envs.vae_training.export`: :func:`export_pretrained`, a run's model in the
  bundled form (written by :func:`lidar_nav_envs.pretrained.save`).

Importing the package does not import torch.
"""

from __future__ import annotations

from lidar_nav_envs.vae_training.batches import evaluate
from lidar_nav_envs.vae_training.config import (
    BUDGET_FIELDS,
    MODEL_KINDS,
    PRECISIONS,
    RENAMED_MODEL_KINDS,
    ModelKind,
    TrainingConfig,
    build_for,
)
from lidar_nav_envs.vae_training.export import export_pretrained
from lidar_nav_envs.vae_training.loop import (
    BASE_RATE_SCANS,
    LOG_COLUMNS,
    TrainingResult,
    train_vae,
)
from lidar_nav_envs.vae_training.run_folder import (
    SNAPSHOT_FOLDER,
    RunError,
    list_snapshots,
    load_checkpoint,
    save_snapshot,
    snapshot_model,
    snapshot_path,
    trained_model,
)

__all__ = [
    "BASE_RATE_SCANS",
    "BUDGET_FIELDS",
    "LOG_COLUMNS",
    "MODEL_KINDS",
    "PRECISIONS",
    "RENAMED_MODEL_KINDS",
    "SNAPSHOT_FOLDER",
    "ModelKind",
    "RunError",
    "TrainingConfig",
    "TrainingResult",
    "build_for",
    "evaluate",
    "export_pretrained",
    "list_snapshots",
    "load_checkpoint",
    "save_snapshot",
    "snapshot_model",
    "snapshot_path",
    "train_vae",
    "trained_model",
]
