"""torch models (imports torch): the VAE architectures, their loss, and the encoder adapter."""

from __future__ import annotations

try:
    import torch  # noqa: F401
except ImportError as error:  # pragma: no cover - depends on the installation
    from gymnasium.error import DependencyNotInstalled

    raise DependencyNotInstalled(
        "lidar_nav_envs.models needs torch: pip install torch, then 'lidar-nav-envs[torch]'"
    ) from error

from lidar_nav_envs.models.architectures import build_model
from lidar_nav_envs.models.image_vae import ImageVAE
from lidar_nav_envs.models.losses import ELBOParts, negative_elbo
from lidar_nav_envs.models.range_vae import RangeVAE
from lidar_nav_envs.models.torch_encoder import TorchEncoder
from lidar_nav_envs.models.vae import VAEOutput

__all__ = [
    "ELBOParts",
    "ImageVAE",
    "RangeVAE",
    "TorchEncoder",
    "VAEOutput",
    "build_model",
    "negative_elbo",
]
