"""The VAE architectures by name (:data:`ARCHITECTURES`) and :func:`build_model`.

:func:`build_model` rebuilds a model from the ``architecture`` name and the params
:meth:`~lidar_nav_envs.models.vae.VAE.config` returns (the JSON sidecar of a bundled model).
"""

from __future__ import annotations

import inspect
from typing import Any

from lidar_nav_envs.models.image_vae import ImageVAE
from lidar_nav_envs.models.range_vae import RangeVAE
from lidar_nav_envs.models.vae import VAE

__all__ = ["ARCHITECTURES", "build_model"]

ARCHITECTURES: dict[str, type[VAE]] = {
    ImageVAE.architecture: ImageVAE,
    RangeVAE.architecture: RangeVAE,
}
"""Architecture name (as in a model's JSON sidecar) -> class."""


def build_model(architecture: str, **params: Any) -> VAE:
    """A fresh model from its architecture name and constructor params (a sidecar's fields).

    ``build_model(model.architecture, **model.config())`` rebuilds ``model``'s architecture
    (the weights are loaded separately).

    Raises:
        ValueError: unknown ``architecture`` (the known names are listed).
        TypeError: a param the architecture does not take (the known ones are listed), or one
            of the wrong type.
    """
    cls = ARCHITECTURES.get(architecture) if isinstance(architecture, str) else None
    if cls is None:
        raise ValueError(f"unknown architecture {architecture!r}; known: {sorted(ARCHITECTURES)}")
    known = list(inspect.signature(cls).parameters)
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise TypeError(f"{architecture}: unknown param(s) {unknown}; known params: {known}")
    return cls(**params)
