"""Bundled pretrained encoders (importable as ``lidar_nav_envs.pretrained``)."""

from __future__ import annotations


def list_models() -> list[str]:
    """Names of the bundled models."""
    return []


__all__ = ["list_models"]
