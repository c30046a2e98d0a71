"""Adapt a torch module with the encoder protocol to numpy in, numpy out."""

from __future__ import annotations

import numpy as np
import torch


class TorchEncoder:
    """Runs ``module.encode`` in eval and inference mode on numpy batches.

    The module has ``input_kind``, ``latent_dim`` and ``encode(x) -> (mean, std)`` on tensors:
    ``(N, num_beams)`` float32 ranges, or ``(N, 1, size, size)`` float32 images (0 or 1).

    Args:
        module: the torch module (put in eval mode; its parameters are not changed).
        device: where to run it (default: the device of its first parameter, else CPU).
    """

    def __init__(self, module: torch.nn.Module, device: str | torch.device | None = None) -> None:
        self.module = module.eval()
        if device is None:
            first = next(module.parameters(), None)
            device = first.device if first is not None else torch.device("cpu")
        self.device = torch.device(device)
        self.input_kind = module.input_kind
        self.latent_dim = int(module.latent_dim)
        for optional in ("image_config", "num_beams"):
            if hasattr(module, optional):
                setattr(self, optional, getattr(module, optional))

    def encode(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        batch = torch.from_numpy(np.asarray(inputs, dtype=np.float32))
        if self.input_kind == "image" and batch.ndim == 3:
            batch = batch[:, None]
        with torch.inference_mode():
            mean, std = self.module.encode(batch.to(self.device))
        return mean.float().cpu().numpy(), std.float().cpu().numpy()
