"""Small encoders that follow the protocol, for the wrapper tests (no training)."""

from __future__ import annotations

import numpy as np


class ChunkMeanEncoder:
    """A numpy range encoder: latent i = mean range of beam chunk i; std = chunk std."""

    input_kind = "ranges"

    def __init__(self, latent_dim: int = 8, num_beams: int | None = None) -> None:
        self.latent_dim = latent_dim
        if num_beams is not None:
            self.num_beams = num_beams

    def encode(self, inputs):
        chunks = np.array_split(np.asarray(inputs, dtype=np.float32), self.latent_dim, axis=1)
        mean = np.stack([c.mean(axis=1) for c in chunks], axis=1)
        std = np.stack([c.std(axis=1) for c in chunks], axis=1)
        return mean, std


def tiny_torch_image_encoder(latent_dim: int = 4):
    """A torch module with the protocol: pooled conv features -> (mean, softplus std)."""
    import torch

    class TinyImageEncoder(torch.nn.Module):
        input_kind = "image"

        def __init__(self) -> None:
            super().__init__()
            torch.manual_seed(0)
            self.latent_dim = latent_dim
            self.conv = torch.nn.Conv2d(1, 4, 5, stride=4)
            self.head = torch.nn.Linear(4 * 4 * 4, 2 * latent_dim)
            self.training_flag_seen = None

        def encode(self, x):
            self.training_flag_seen = self.training
            features = torch.nn.functional.adaptive_avg_pool2d(torch.relu(self.conv(x)), 4)
            out = self.head(features.flatten(1))
            mean, raw = out.chunk(2, dim=1)
            return mean, torch.nn.functional.softplus(raw)

    return TinyImageEncoder()


def make_chunk_encoder():
    """A factory, for the ``module:attribute`` form."""
    return ChunkMeanEncoder(latent_dim=6)
