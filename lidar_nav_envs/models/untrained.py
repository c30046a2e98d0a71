"""The VAEs' architectures at their initial weights: encoders that learned nothing.

An untrained network is a random non-linear map of the scan; the encoder board
(``results/board``) uses it as a member that is neither trained nor a fixed hand-made map.
Called without arguments, each works as an encoder spec
(``lidar_nav_envs.models.untrained:untrained_range_vae``).
"""

from __future__ import annotations

import torch

from lidar_nav_envs._validation import check_integer
from lidar_nav_envs.global_rngs import global_rngs_kept
from lidar_nav_envs.models.image_vae import ImageVAE
from lidar_nav_envs.models.range_vae import RangeVAE
from lidar_nav_envs.models.vae import VAE

__all__ = ["untrained_image_vae", "untrained_range_vae"]


def _initialised(cls: type[VAE], seed: int, latent_dim: int) -> VAE:
    """``cls(latent_dim=latent_dim)`` initialised from torch seed ``seed``, in eval mode; the
    caller's global generators are left as they were."""
    check_integer(cls.__name__, "seed", seed, low=0, high=2**63 - 1)
    check_integer(cls.__name__, "latent_dim", latent_dim, low=1, high=4096)
    with global_rngs_kept():
        torch.manual_seed(seed)
        model = cls(latent_dim=latent_dim)
    return model.eval()


def untrained_range_vae(*, seed: int = 0, latent_dim: int = 16) -> RangeVAE:
    """The paper's range VAE at its initialisation from ``seed`` (eval mode, float32)."""
    return _initialised(RangeVAE, seed, latent_dim)  # type: ignore[return-value]


def untrained_image_vae(*, seed: int = 0, latent_dim: int = 16) -> ImageVAE:
    """The paper's occupancy-image VAE at its initialisation from ``seed`` (eval mode)."""
    return _initialised(ImageVAE, seed, latent_dim)  # type: ignore[return-value]
