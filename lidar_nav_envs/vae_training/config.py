"""What a VAE training run is: :class:`TrainingConfig` (model, budget, seed, precision, the
likelihood's options), the budget a resumed run may change, and :func:`build_for`, the untrained
model a configuration names.

torch is imported only when a model is built.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from lidar_nav_envs._runtime import PRECISION_CHOICES, check_precision
from lidar_nav_envs._validation import check_integer, check_number, refuse_renamed

ModelKind = Literal["image", "range"]
MODEL_KINDS: tuple[ModelKind, ...] = ("image", "range")
RENAMED_MODEL_KINDS: dict[str, ModelKind] = {"raw": "range"}
"""``model`` values used before 0.1.0 -> their names; an old one is refused with the new name."""
PRECISIONS = PRECISION_CHOICES

BUDGET_FIELDS = ("epochs", "max_images", "snapshot_every_images")
"""Fields a resumed run may change: it then trains on to the new budget."""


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
        precision: ``"fp32"`` (default) or ``"bf16"`` (autocast, only when asked for: the fast
            path on CPUs with AMX, emulated and 3-30x slower elsewhere; another run than fp32).
            Never chosen by the CPU; ``"auto"`` (before 0.1.0) is refused.
        channels_last: channels-last memory format for the image VAE.
        validation_scans: at most this many validation scans are scored per epoch.
        checkpoint_every: also checkpoint every this many batches within an epoch.
        init_from: start from these weights instead of a fresh initialisation: a run folder
            of this trainer, a model ``lidar-nav export-vae`` wrote (``FOLDER/NAME`` or
            ``FOLDER/NAME.json``; its weights are the run's rounded to float16) or a bundled
            model's name (``lidar-nav models``); the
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
            :func:`~lidar_nav_envs.models.losses.soft_occupancy` of the image with this sigma in
            pixels (1 on occupied pixels, ``exp(-d^2 / (2 sigma^2))`` at ``d`` pixels from the
            nearest one), so a drawing a few pixels off still earns likelihood; the small-object
            weights spread the same way (``1 + (w - 1) * soft``). The encoder sees the binary
            image; validation losses stay the paper's. 0: the paper's binary target.
        focal_gamma: image VAE: each pixel's likelihood term is multiplied by
            ``(1 - p_t)^gamma`` (a focal loss; ``p_t`` the probability the decoder gives the
            target), so pixels already drawn well count less and a pole's few hard pixels
            are not outweighed by the easy free space and walls. Validation losses stay the
            paper's. 0: the paper's ELBO.
        kl_warmup_images: the KL weight rises linearly from 0 to ``beta`` over this many
            training images (Bowman et al.'s KL annealing), so that the decoder learns to use
            the latent before the KL term prices it; 0: ``beta`` from the start (the paper).
        coordinate_channels: image VAE: every convolution also sees the pixels' column and
            row as two more channels (:class:`~lidar_nav_envs.models.ImageVAE`'s
            ``coordinate_channels``, a deviation from the paper's architecture, named in the
            bundled model), so that the decoder can draw a small object where the latent says
            it is. ``False``: the paper's layers.
        decoder_only: train the decoder alone: the encoder, and so the latent an agent sees,
            stays as ``init_from`` has it (its batch-norm statistics too; the KL term is then
            constant). A fine-tuning that changes how the room and the pole are drawn from the
            same latent. Needs ``init_from``.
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
    precision: str = "fp32"
    channels_last: bool = True
    validation_scans: int = 2000
    checkpoint_every: int = 200
    init_from: str | None = None
    small_object_weight: float = 1.0
    base_rate_bias: bool = False
    soft_target_px: float = 0.0
    focal_gamma: float = 0.0
    kl_warmup_images: int = 0
    coordinate_channels: bool = False
    decoder_only: bool = False
    snapshot_every_images: int | None = None

    def __post_init__(self) -> None:
        name = type(self).__name__
        refuse_renamed(f"{name}.model", self.model, RENAMED_MODEL_KINDS)
        if self.model not in MODEL_KINDS:
            raise ValueError(f"{name}.model must be one of {MODEL_KINDS}, got {self.model!r}")
        check_precision(self.precision, f"{name}.precision")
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
                f"{name}.init_from must be a run folder, an exported model or a bundled model "
                "name, got "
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
        check_number(name, "focal_gamma", self.focal_gamma, low=0.0, high=10.0)
        if self.focal_gamma and self.model != "image":
            raise ValueError(
                f"{name}.focal_gamma reweights the image VAE's Bernoulli pixels; the "
                f"{self.model!r} model has none"
            )
        check_integer(name, "kl_warmup_images", self.kl_warmup_images, low=0, high=10**12)
        if not isinstance(self.coordinate_channels, bool):
            raise ValueError(
                f"{name}.coordinate_channels must be a bool, got {self.coordinate_channels!r}"
            )
        if self.coordinate_channels and self.model != "image":
            raise ValueError(
                f"{name}.coordinate_channels is a layout of the image VAE's convolutions; the "
                f"{self.model!r} model has another"
            )
        if not isinstance(self.decoder_only, bool):
            raise ValueError(f"{name}.decoder_only must be a bool, got {self.decoder_only!r}")
        if self.decoder_only and self.init_from is None:
            raise ValueError(
                f"{name}.decoder_only keeps the encoder as it is; it needs init_from (the "
                "trained model whose decoder to train)"
            )
        if self.snapshot_every_images is not None:
            check_integer(
                name, "snapshot_every_images", self.snapshot_every_images, low=1, high=10**12
            )


def kl_weight(config: TrainingConfig, images_seen: int) -> float:
    """The KL term's weight after ``images_seen`` training images: ``beta``, ramped up from 0
    over the first ``kl_warmup_images``."""
    if config.kl_warmup_images == 0:
        return config.beta
    return config.beta * min(1.0, images_seen / config.kl_warmup_images)


def build_for(config: TrainingConfig, lidar: dict[str, Any]):
    """The untrained model for ``config`` and the dataset's sensor."""
    from lidar_nav_envs.models import ImageVAE, RangeVAE

    if config.model == "image":
        return ImageVAE(
            latent_dim=config.latent_dim, coordinate_channels=config.coordinate_channels
        )
    return RangeVAE(
        latent_dim=config.latent_dim,
        num_beams=lidar["num_beams"],
        max_range=lidar["max_range"],
        full_circle=lidar["fov_deg"] >= 360.0,
    )
