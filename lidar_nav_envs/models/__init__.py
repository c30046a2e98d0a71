"""torch models (imports torch): encoder adapters and, later, the VAE architectures."""

from __future__ import annotations

try:
    import torch  # noqa: F401
except ImportError as error:  # pragma: no cover - depends on the installation
    from gymnasium.error import DependencyNotInstalled

    raise DependencyNotInstalled(
        "lidar_nav_envs.models needs torch: pip install torch, then 'lidar-nav-envs[torch]'"
    ) from error

from lidar_nav_envs.models.torch_encoder import TorchEncoder

__all__ = ["TorchEncoder"]
