"""The encoder protocol: what :class:`~lidar_nav_envs.wrappers.LatentObservation` runs.

Any object with these three members is an encoder; it needs no base class and no torch::

    class MyEncoder:
        input_kind = "image"        # or "ranges"
        latent_dim = 16
        def encode(self, inputs):   # numpy in, numpy out
            ...
            return mean, std        # each float32 (N, latent_dim)

``encode`` receives a batch in the form ``input_kind`` names:

- ``"ranges"``: float32 ``(N, num_beams)``, the env's scan in metres with ``0.0`` for beams
  without a valid return (the encoder does its own normalisation and filling).
- ``"image"``: bool ``(N, size, size)`` occupancy images from
  :func:`lidar_nav_envs.preprocessing.occupancy_images` (True = occupied).

and returns the posterior's mean and standard deviation, each float32 ``(N, latent_dim)``. A
deterministic encoder returns zeros as ``std``. Optional members the wrappers check where
present: ``image_config`` (an :class:`~lidar_nav_envs.preprocessing.OccupancyImageConfig`, for
image encoders trained at another resolution) and ``num_beams`` (for range encoders).

A ``torch.nn.Module`` with the same three members, whose ``encode`` takes and returns tensors,
is adapted automatically (:class:`lidar_nav_envs.models.TorchEncoder`). A string is an *encoder
spec* (:func:`resolve_encoder`): a bundled model's name, ``package.module:attribute``, or a model
exported by ``lidar-nav export-vae``. The encoder that an agent trained end to end lives in its
run folder; :func:`lidar_nav_envs.rl.load_agent_encoder` loads it (this module, below the RL
layer, reads no run folders).
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

InputKind = Literal["ranges", "image"]
INPUT_KINDS: tuple[InputKind, ...] = ("ranges", "image")


@runtime_checkable
class Encoder(Protocol):
    """See the module docstring."""

    input_kind: InputKind
    latent_dim: int

    def encode(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


def _is_torch_module(obj: Any) -> bool:
    return any(
        cls.__module__.startswith("torch.nn") and cls.__name__ == "Module"
        for cls in type(obj).__mro__
    )


def load_model(spec: str) -> Any:
    """The torch model a string names: a bundled model's name, or a model exported by
    ``lidar-nav export-vae`` (``FOLDER/NAME``, ``FOLDER/NAME.json`` or a folder holding one
    such model; see :func:`resolve_encoder`). The whole VAE, decoder included, in eval mode.

    Raises:
        KeyError: neither a bundled model nor an exported file (the message lists the
            bundled models).
        ValueError: a run folder, or a folder of several exported models.
    """
    from lidar_nav_envs.pretrained import list_models, load

    path = Path(spec)
    # FOLDER/NAME names FOLDER/NAME.json, dots in NAME included (``range-x20-beta0.3``)
    sidecar = path.with_name(path.name + ".json")
    if spec in list_models() or not (path.exists() or sidecar.exists()):
        return load(spec)  # a KeyError names the bundled models
    if path.is_dir():
        if (path / "config.json").is_file():
            raise ValueError(
                f"{spec} is a run folder, not an encoder: an agent's trained encoder loads with "
                "lidar_nav_envs.rl.load_agent_encoder (lidar-nav bench-encoders takes the folder "
                "itself); a VAE training run becomes one with lidar-nav export-vae"
            )
        sidecars = sorted(path.glob("*.json"))
        if len(sidecars) != 1:
            found = ", ".join(p.stem for p in sidecars) or "none"
            raise ValueError(
                f"{spec} holds {len(sidecars)} exported models ({found}): name one as {spec}/NAME"
            )
        return load(sidecars[0].stem, folder=path)
    if path.suffix in (".json", ".safetensors"):
        return load(path.stem, folder=path.parent)
    return load(path.name, folder=path.parent)


def resolve_encoder(encoder: Any, *, precision: str = "fp32") -> Encoder:
    """An :class:`Encoder` from an encoder spec, a torch module, or a protocol object.

    A string is one of:

    - a bundled model's name (``lidar-nav models``);
    - ``"package.module:attribute"``: imports ``package.module`` (running its code) and uses
      the attribute: an encoder object, or a class or factory called without arguments;
    - a model exported by ``lidar-nav export-vae``: ``FOLDER/NAME`` (or ``FOLDER/NAME.json``)
      for ``FOLDER/NAME.json`` and ``NAME.safetensors``, or a folder holding one such model.

    A run folder is refused with a pointer to what loads it. Torch modules run in
    ``precision`` (``"fp32"`` or ``"bf16"``, see :class:`lidar_nav_envs.models.TorchEncoder`);
    other encoders ignore it.
    """
    if isinstance(encoder, str):
        if ":" in encoder:
            module_name, _, attribute = encoder.partition(":")
            try:
                target = getattr(importlib.import_module(module_name), attribute)
            except (ImportError, AttributeError) as error:
                raise ValueError(f"cannot load encoder {encoder!r}: {error}") from error
            # A class or a factory is called; an encoder object is used as it is.
            encoder = (
                target if hasattr(target, "encode") and not isinstance(target, type) else (target())
            )
        else:
            encoder = load_model(encoder)
    if _is_torch_module(encoder) and not isinstance(encoder, Encoder):
        raise TypeError(
            f"{type(encoder).__name__} is a torch module without the encoder protocol: give it "
            "`input_kind`, `latent_dim` and `encode(x) -> (mean, std)`"
        )
    if _is_torch_module(encoder):
        from lidar_nav_envs.models import TorchEncoder

        encoder = TorchEncoder(encoder, precision=precision)
    missing = [
        name for name in ("input_kind", "latent_dim", "encode") if not hasattr(encoder, name)
    ]
    if missing:
        raise TypeError(
            f"{type(encoder).__name__} is not an encoder: it lacks {missing} (see "
            "lidar_nav_envs.encoders for the protocol)"
        )
    if encoder.input_kind not in INPUT_KINDS:
        raise ValueError(
            f"{type(encoder).__name__}.input_kind must be one of {INPUT_KINDS}, got "
            f"{encoder.input_kind!r}"
        )
    if not isinstance(encoder.latent_dim, (int, np.integer)) or encoder.latent_dim < 1:
        raise ValueError(
            f"{type(encoder).__name__}.latent_dim must be a positive integer, got "
            f"{encoder.latent_dim!r}"
        )
    return encoder


def encode_checked(encoder: Encoder, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run ``encoder.encode`` and check what it returns (shapes, finiteness), as float32."""
    result = encoder.encode(inputs)
    name = type(encoder).__name__
    if not (isinstance(result, tuple) and len(result) == 2):
        raise TypeError(f"{name}.encode must return a tuple (mean, std)")
    expected = (len(inputs), int(encoder.latent_dim))
    mean, std = (np.asarray(part, dtype=np.float32) for part in result)
    for label, part in (("mean", mean), ("std", std)):
        if part.shape != expected:
            raise ValueError(
                f"{name}.encode returned {label} of shape {part.shape}, expected {expected}"
            )
        if not np.all(np.isfinite(part)):
            raise ValueError(f"{name}.encode returned a non-finite {label}")
    return mean, std
