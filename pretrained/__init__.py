"""Bundled pretrained encoders (importable as ``lidar_nav_envs.pretrained``).

Each model is ``<name>.safetensors`` (float16 weights) with a sidecar ``<name>.json`` in this
package's folder. The sidecar records the architecture and its parameters, the latent size and
beta, the dataset (env, rooms, trajectories, seed, split sizes), the training budget (images
seen, epochs, precision), the final train and validation losses, and the sha256 of the weights.
:func:`list_models` reads the sidecars; :func:`load` checks the weights' sha256, builds the
architecture and loads the weights (as float32) without unpickling anything. :func:`save`
writes a model in this form (``lidar-nav export-vae`` through
:func:`lidar_nav_envs.vae_training.export_pretrained`, which adds what the run trained on).
Importing this package imports neither torch nor any training code.

Names used before 0.1.0 (``raw-vae-*``, :data:`RENAMED_MODELS`) are refused with the current name.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

from lidar_nav_envs._validation import refuse_renamed

SIDECAR_SUFFIX = ".json"
WEIGHTS_SUFFIX = ".safetensors"
MODEL_ENTRIES = ("name", "architecture", "params", "input_kind", "latent_dim", "weights")
"""The sidecar entries :func:`save` takes from the model itself (what :func:`load` reads)."""

RENAMED_MODELS: dict[str, str] = {
    "raw-vae-simple-k16": "range-vae-simple-k16",
    "raw-vae-cluttered-k32": "range-vae-cluttered-k32",
    "raw-vae-real-k16": "range-vae-real-k16",
}
"""Bundled names used before 0.1.0 -> the names of the same models now."""


class PretrainedError(ValueError):
    """A bundled model's files are missing, damaged or inconsistent (the message names them)."""


def _folder():
    return resources.files(__name__)


def list_models() -> list[str]:
    """Names of the bundled models, sorted."""
    return sorted(
        entry.name.removesuffix(SIDECAR_SUFFIX)
        for entry in _folder().iterdir()
        if entry.name.endswith(SIDECAR_SUFFIX)
    )


def _current_name(name: str) -> str:
    """``name``; a name used before 0.1.0 is refused with its current name."""
    try:
        refuse_renamed("the bundled model", name, RENAMED_MODELS)
    except ValueError as error:
        raise KeyError(str(error)) from None
    return name


def metadata(name: str) -> dict[str, Any]:
    """The sidecar of a bundled model; ``KeyError`` naming the known models if unknown.

    An old name (:data:`RENAMED_MODELS`) gets a ``KeyError`` that names the current one.
    """
    name = _current_name(name)
    return _sidecar(name)


def _sidecar(name: str) -> dict[str, Any]:
    if not isinstance(name, str) or name not in list_models():
        known = ", ".join(list_models()) or "none"
        raise KeyError(f"unknown pretrained model {name!r}; bundled models: {known}")
    return _read_sidecar(name, _folder() / f"{name}{SIDECAR_SUFFIX}")


def _read_sidecar(name: str, path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise PretrainedError(f"the sidecar of {name!r} ({path}) is not valid JSON") from error


def load_weights_file(path, expected_sha256: str | None = None) -> dict[str, Any]:
    """Tensors of a ``.safetensors`` file, after checking its sha256 where one is given."""
    from safetensors import SafetensorError
    from safetensors.torch import load as load_safetensors

    try:
        data = path.read_bytes()
    except FileNotFoundError as error:
        raise PretrainedError(f"weights file {path} is missing") from error
    if expected_sha256 is not None and hashlib.sha256(data).hexdigest() != expected_sha256:
        raise PretrainedError(
            f"{path} does not match the sha256 in its sidecar: the file is damaged or truncated"
        )
    try:
        return load_safetensors(data)
    except (SafetensorError, ValueError, OSError) as error:
        raise PretrainedError(f"{path} is not a readable safetensors file: {error}") from error


def load(name: str, *, folder: str | os.PathLike | None = None):
    """A bundled model by name: a float32 torch module in eval mode, with ``.metadata``.

    It follows the encoder protocol, so ``LatentObservation(env, encoder=name)`` runs it.
    ``folder``: load the model ``name`` exported into this folder instead (by
    ``lidar-nav export-vae``, :func:`lidar_nav_envs.vae_training.export_pretrained`).
    Raises ``KeyError`` (unknown name, listing the known ones) or :class:`PretrainedError`
    (missing, damaged or truncated files, weights that do not fit the architecture).
    """
    if folder is None:
        name = _current_name(name)
        meta, weights_folder = _sidecar(name), _folder()
    else:
        weights_folder = Path(folder)
        path = weights_folder / f"{name}{SIDECAR_SUFFIX}"
        if not path.is_file():
            raise PretrainedError(f"{path} not found: no model {name!r} exported into {folder}")
        meta = _read_sidecar(name, path)
    try:
        import torch  # noqa: F401
    except ImportError as error:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            f"loading {name!r} needs torch: pip install torch, then 'lidar-nav-envs[torch]'"
        ) from error
    from lidar_nav_envs.models import build_model

    weights = meta["weights"]
    tensors = load_weights_file(weights_folder / weights["file"], weights["sha256"])
    model = build_model(meta["architecture"], **meta["params"])
    reference = model.state_dict()
    missing, unexpected = (
        sorted(set(reference) - set(tensors)),
        sorted(set(tensors) - set(reference)),
    )
    if missing or unexpected:
        raise PretrainedError(
            f"the weights of {name!r} do not fit {meta['architecture']} "
            f"{meta['params']}: missing {missing}, unexpected {unexpected}"
        )
    try:
        model.load_state_dict({key: tensors[key].to(reference[key].dtype) for key in reference})
    except RuntimeError as error:  # shapes differ
        raise PretrainedError(
            f"the weights of {name!r} do not fit {meta['architecture']} {meta['params']}: {error}"
        ) from error
    model.eval()
    model.metadata = meta
    return model


def save(model, name: str, folder: str | os.PathLike, *, details: Mapping[str, Any]) -> Path:
    """Write ``model`` in the bundled form into ``folder``; returns the sidecar's path.

    ``<name>.safetensors`` holds the model's tensors (floating-point ones as float16),
    ``<name>.json`` the entries :data:`MODEL_ENTRIES`, taken from the model (its
    ``architecture``, ``config()`` as ``params``, ``input_kind``, ``latent_dim``; the weights'
    file, dtype, size and sha256), beside ``details``: what the model was trained on and how
    (e.g. ``beta``, ``dataset``, ``training``, ``losses``), which may not set those entries.
    ``load(name, folder=folder)`` loads it back. Needs torch and safetensors.
    """
    import torch
    from safetensors.torch import save as save_safetensors

    from lidar_nav_envs.io import atomic_write, write_json

    clash = sorted(set(details) & set(MODEL_ENTRIES))
    if clash:
        raise ValueError(f"details may not set {clash}: save takes them from the model")
    state = {
        key: (value.to(torch.float16) if value.is_floating_point() else value).contiguous()
        for key, value in model.state_dict().items()
    }
    data = save_safetensors(state)
    folder = Path(folder)
    weights_path = folder / f"{name}{WEIGHTS_SUFFIX}"
    with atomic_write(weights_path) as handle:
        handle.write(data)
    sidecar = {
        "name": name,
        "architecture": model.architecture,
        "params": model.config(),
        "input_kind": model.input_kind,
        "latent_dim": model.latent_dim,
        **details,
        "weights": {
            "file": weights_path.name,
            "dtype": "float16",
            "bytes": len(data),
            "sha256": hashlib.sha256(data).hexdigest(),
        },
    }
    return write_json(folder / f"{name}{SIDECAR_SUFFIX}", sidecar)


def record_metrics(name: str, key: str, figures: Mapping[str, Any], folder=None) -> Path:
    """Add (or replace) the entry ``key`` of a bundled model's sidecar, atomically.

    For figures measured after the model was made (e.g. ``"pole_metrics"`` from
    ``lidar-nav bench-encoders --record-in-sidecars``); the weights and every other entry stay
    as they are, and a sidecar without the entry loads as before. ``folder``: where the sidecar
    lies (default: the bundled models' folder; a source checkout's ``pretrained/``).
    """
    from lidar_nav_envs.io import write_json

    name = _current_name(name)
    path = Path(folder or str(_folder())) / f"{name}.json"
    if not path.exists():
        raise KeyError(f"no sidecar {path} for the bundled model {name!r}")
    sidecar = json.loads(path.read_text())
    sidecar[key] = dict(figures)
    return write_json(path, sidecar)


__all__ = [
    "MODEL_ENTRIES",
    "RENAMED_MODELS",
    "PretrainedError",
    "list_models",
    "load",
    "load_weights_file",
    "metadata",
    "record_metrics",
    "save",
]
