"""Bundled pretrained encoders (importable as ``lidar_nav_envs.pretrained``).

Each model is a weight file with a JSON sidecar of the same name in this package's folder;
:func:`list_models` reads the sidecars, :func:`load` builds the model they describe.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any


def _sidecars() -> dict[str, Any]:
    folder = resources.files(__name__)
    found = {}
    for entry in folder.iterdir():
        if entry.name.endswith(".json"):
            found[entry.name.removesuffix(".json")] = entry
    return found


def list_models() -> list[str]:
    """Names of the bundled models, sorted."""
    return sorted(_sidecars())


def metadata(name: str) -> dict[str, Any]:
    """The sidecar of a bundled model (architecture, latent size, training data and budget)."""
    sidecars = _sidecars()
    if name not in sidecars:
        known = ", ".join(sorted(sidecars)) or "none yet"
        raise KeyError(f"unknown pretrained model {name!r}; bundled models: {known}")
    return json.loads(sidecars[name].read_text())


def load(name: str) -> Any:
    """Load a bundled model by name, ready for :class:`~lidar_nav_envs.wrappers.LatentObservation`.

    Raises ``KeyError`` naming the known models for an unknown name.
    """
    meta = metadata(name)
    raise NotImplementedError(
        f"{name!r} is listed ({meta.get('architecture')}) but this version cannot build it"
    )


__all__ = ["list_models", "load", "metadata"]
