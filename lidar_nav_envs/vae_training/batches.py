"""What the model is fed: scans (metres) turned into input batches with their likelihood weights
and targets (:class:`Inputs`), the seeded latent noise of each batch, bf16 autocast, and the
validation score (:func:`evaluate`).

torch is imported only inside the functions that use it.
"""

from __future__ import annotations

import numpy as np

from lidar_nav_envs.datasets import ScanDataset
from lidar_nav_envs.vae_training.config import TrainingConfig


class Inputs:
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
        its :func:`~lidar_nav_envs.models.losses.soft_occupancy`."""
        return None if soft_target_px == 0.0 else self._soft(images, soft_target_px)

    def _soft(self, images, soft_target_px: float):
        import torch

        from lidar_nav_envs.models.losses import soft_occupancy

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


def noise_generator(seed: int, *parts: int):
    """The torch generator of the latent noise drawn for the batch named by ``(seed, *parts)``."""
    import torch

    state = np.random.SeedSequence([seed, *parts]).generate_state(2, dtype=np.uint64)
    return torch.Generator().manual_seed(int(state[0] >> np.uint64(1)))


def autocast(config: TrainingConfig):
    """bf16 autocast on the CPU where ``config`` asks for bf16; a no-op context otherwise."""
    import torch

    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=config.precision == "bf16")


def evaluate(
    model, config: TrainingConfig, inputs: Inputs, ranges: np.ndarray, batch_size: int = 64
) -> tuple[float, float, float]:
    """Mean loss, reconstruction and KL over ``ranges`` (eval mode, fixed latent noise)."""
    import torch

    from lidar_nav_envs.models import negative_elbo

    model.eval()
    totals = np.zeros(3)
    with torch.no_grad():
        for first in range(0, len(ranges), batch_size):
            part = ranges[first : first + batch_size]
            with autocast(config):
                loss, parts = negative_elbo(
                    model,
                    inputs(part),
                    config.beta,
                    generator=noise_generator(config.seed, 2**32, first),
                )
            totals += len(part) * np.array(
                [loss.item(), parts.reconstruction.item(), parts.kl.item()]
            )
    model.train()
    mean = totals / max(len(ranges), 1)
    return float(mean[0]), float(mean[1]), float(mean[2])
