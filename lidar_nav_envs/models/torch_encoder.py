"""Adapt a torch module with the encoder protocol to numpy in, numpy out."""

from __future__ import annotations

import numpy as np
import torch

from lidar_nav_envs._runtime import check_precision


class TorchEncoder:
    """Runs ``module.encode`` in eval and inference mode on numpy batches.

    The module has ``input_kind``, ``latent_dim`` and ``encode(x) -> (mean, std)`` on tensors:
    ``(N, num_beams)`` float32 ranges, or ``(N, 1, size, size)`` float32 images (0 or 1).

    Args:
        module: the torch module (put in eval mode; its parameters are not changed).
        device: where to run it (default: the device of its first parameter, else CPU).
        precision: ``"fp32"`` (default: float32 latents) or ``"bf16"`` (only when asked for):
            autocast to bfloat16, about 3x faster on CPUs with AMX and 3-30x slower where torch
            emulates it; bf16 latents of the bundled encoders differ from fp32 by about 0.005
            on average and up to about 0.12 (docs/reliability.md). Never chosen by the CPU.

    Image encoders run in the channels-last memory format (``module`` is converted in place):
    in fp32 on one CPU core 1.5-2.6x faster than the default format (``speed/image_encoding.py``),
    with latents within about 4e-6 of it (the bundled image VAEs on 64 test scans).
    """

    def __init__(
        self,
        module: torch.nn.Module,
        device: str | torch.device | None = None,
        precision: str = "fp32",
    ) -> None:
        precision = check_precision(precision, "TorchEncoder precision")
        self.module = module.eval()
        if device is None:
            first = next(module.parameters(), None)
            device = first.device if first is not None else torch.device("cpu")
        self.device = torch.device(device)
        self.precision = precision
        self.input_kind = module.input_kind
        self.latent_dim = int(module.latent_dim)
        for optional in ("image_config", "num_beams", "metadata"):
            if hasattr(module, optional):
                setattr(self, optional, getattr(module, optional))
        self._channels_last = self.input_kind == "image"
        if self._channels_last:
            self.module = self.module.to(memory_format=torch.channels_last)

    def encode(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        batch = torch.from_numpy(np.asarray(inputs, dtype=np.float32))
        if self.input_kind == "image" and batch.ndim == 3:
            batch = batch[:, None]
        batch = batch.to(self.device)
        if self._channels_last:
            batch = batch.contiguous(memory_format=torch.channels_last)
        with (
            torch.inference_mode(),
            torch.autocast(
                self.device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16"
            ),
        ):
            mean, std = self.module.encode(batch)
        return mean.float().cpu().numpy(), std.float().cpu().numpy()
