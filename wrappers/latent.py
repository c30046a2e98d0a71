"""LatentObservation: a frozen encoder's latent of the scan, for one env or a vector env.

:class:`LatentPipeline` turns scans into latents; :class:`LatentObservation` applies it to one
env, :class:`BatchedLatentObservation` to batches of observations, which
:class:`LatentVectorObservation` (gymnasium vector envs) and
:class:`lidar_nav_envs.sb3_adapters.VecLatentObservation` (stable-baselines3) adapt.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import batch_space
from lidar_nav_envs.wrappers._scan import (
    BatchObservationWrapper,
    ScanObservationWrapper,
    env_lidar,
    split_scan_space,
    vector_env_lidar,
)

from lidar_nav_envs.encoders import encode_checked, resolve_encoder
from lidar_nav_envs.preprocessing import OccupancyImageConfig, occupancy_images
from lidar_nav_envs.seeds import LATENT_SAMPLES
from lidar_nav_envs.sensor import LidarConfig

LatentOutput = Literal["mean", "sample", "mean_std"]
LATENT_OUTPUTS = ("mean", "sample", "mean_std")


@dataclass(frozen=True)
class UnrecordedEncoder:
    """What a wrapper's spec holds in place of an encoder object, which it cannot record.

    A spec rebuilds a wrapper from its constructor arguments; a bundled model name or a
    ``"module:attribute"`` string rebuilds the encoder, an object in memory does not. Passed back
    to a wrapper (as ``env.spec.make()`` does), it raises a ``ValueError`` that says so.

    Attributes:
        wrapper: the wrapper's class name.
        encoder_type: ``module.QualifiedName`` of the encoder object that was given.
        bundled_name: the bundled model's name when the object is one
            (:func:`lidar_nav_envs.pretrained.load` sets ``metadata["name"]``), else ``None``.
    """

    wrapper: str
    encoder_type: str
    bundled_name: str | None = None

    @classmethod
    def record(cls, encoder: Any, wrapper: str) -> str | UnrecordedEncoder:
        """``encoder`` itself if a spec can record it (a string), else an ``UnrecordedEncoder``."""
        if isinstance(encoder, (str, UnrecordedEncoder)):
            return encoder
        metadata = getattr(encoder, "metadata", None)
        name = metadata.get("name") if isinstance(metadata, dict) else None
        kind = type(encoder)
        return cls(wrapper, f"{kind.__module__}.{kind.__qualname__}", name)

    def error(self) -> ValueError:
        """The error that rebuilding the wrapper from its spec raises."""
        instead = (
            f"encoder={self.bundled_name!r}"
            if self.bundled_name is not None
            else "encoder= a bundled model name (lidar_nav_envs.pretrained.list_models()) or "
            "'module:attribute' naming the encoder, its class or a factory"
        )
        return ValueError(
            f"{self.wrapper} cannot be rebuilt from its spec: it was made with an encoder object "
            f"({self.encoder_type}), which a spec cannot record; make it with {instead} to get "
            "an env that env.spec.make() can recreate"
        )


class LatentPipeline:
    """Scans -> encoder input -> latent: the one implementation both wrappers use.

    Args:
        encoder: a bundled model name, ``"module:attribute"``, a protocol object or a torch
            module (see :mod:`lidar_nav_envs.encoders`).
        lidar: the sensor that made the scans.
        output: ``"mean"`` (the posterior mean, default), ``"sample"`` (mean + std * N(0, 1),
            drawn from the given generator) or ``"mean_std"`` (both, concatenated).
        precision: ``"fp32"`` (default) or ``"bf16"`` for torch encoders (see
            :class:`LatentObservation`).
    """

    def __init__(
        self,
        encoder: Any,
        lidar: LidarConfig,
        output: LatentOutput = "mean",
        precision: str = "fp32",
    ) -> None:
        if isinstance(encoder, UnrecordedEncoder):
            raise encoder.error()
        if output not in LATENT_OUTPUTS:
            raise ValueError(f"output must be one of {LATENT_OUTPUTS}, got {output!r}")
        self.encoder = resolve_encoder(encoder, precision=precision)
        self.lidar = lidar
        self.output = output
        self.image_config: OccupancyImageConfig | None = None
        name = type(self.encoder).__name__
        if self.encoder.input_kind == "image":
            self.image_config = getattr(self.encoder, "image_config", None) or (
                OccupancyImageConfig()
            )
        else:
            beams = getattr(self.encoder, "num_beams", None)
            if beams is not None and beams != lidar.num_beams:
                raise ValueError(
                    f"encoder {name} takes scans of {beams} beams but the env's lidar has "
                    f"{lidar.num_beams}"
                )
        k = int(self.encoder.latent_dim)
        size = 2 * k if output == "mean_std" else k
        self.space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)

    def inputs(self, scans: np.ndarray) -> np.ndarray:
        """What the encoder takes, for a batch of scans ``(N, num_beams)``."""
        if self.image_config is not None:
            return occupancy_images(scans, self.lidar, self.image_config)
        return np.asarray(scans, dtype=np.float32)

    def __call__(self, scans: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        mean, std = encode_checked(self.encoder, self.inputs(scans))
        if self.output == "mean":
            return mean
        if self.output == "sample":
            return mean + std * rng.standard_normal(mean.shape, dtype=np.float32)
        return np.concatenate([mean, std], axis=1)


class LatentObservation(ScanObservationWrapper, gym.utils.RecordConstructorArgs):
    """The latent of a frozen encoder instead of the scan.

    The encoder runs in inference mode without gradients; image encoders get the occupancy
    image the wrapper draws from the scan, range encoders the scan itself.

    Args:
        env: an env whose observation is a scan (``Box``) or ``Dict(scan=..., ...)``.
        encoder: a bundled model name (``lidar_nav_envs.pretrained.list_models()``),
            ``"module:attribute"``, an object following :mod:`lidar_nav_envs.encoders`, or a
            torch module with that protocol.
        output: ``"mean"`` (default), ``"sample"`` (drawn from the env's ``np_random``) or
            ``"mean_std"``.
        lidar: the sensor (default: the env's ``lidar`` attribute).
        precision: ``"fp32"`` (default, on every machine) or ``"bf16"`` for torch encoders
            (about 4x faster on CPUs with AMX, slower where torch emulates bf16; latents differ
            by about 0.005, up to about 0.12: docs/reliability.md). An agent trained on bf16
            latents sees them again through its own ``policy.make_env()``.

    Observation: ``Box(-inf, inf, (k,) or (2k,), float32)``; in a ``Dict`` the key becomes
    ``"latent"``. For vector envs use :class:`LatentVectorObservation`, which encodes all
    sub-envs in one batch.

    Spec: a bundled name or ``"module:attribute"`` is recorded, so ``env.spec.make()`` rebuilds
    the wrapper; an encoder object is recorded as an :class:`UnrecordedEncoder`, and
    ``env.spec.make()`` raises a ``ValueError`` naming it and what to pass instead.
    """

    output_key = "latent"

    def __init__(
        self,
        env: gym.Env,
        *,
        encoder: Any,
        output: LatentOutput = "mean",
        lidar: LidarConfig | None = None,
        precision: str = "fp32",
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            encoder=UnrecordedEncoder.record(encoder, type(self).__name__),
            output=output,
            lidar=lidar,
            precision=precision,
        )
        super().__init__(env)
        self.pipeline = LatentPipeline(
            encoder, lidar or env_lidar(env, type(self).__name__), output, precision
        )
        self._set_output_space(self.pipeline.space)

    def transform_scans(self, scans: np.ndarray) -> np.ndarray:
        return self.pipeline(scans, self.np_random)


class BatchedLatentObservation:
    """Batches of scan observations -> batches of latent observations: one encoder call per batch.

    The one implementation behind both vector adapters, :class:`LatentVectorObservation`
    (gymnasium vector envs) and :class:`lidar_nav_envs.sb3_adapters.VecLatentObservation`
    (stable-baselines3 ``VecEnv``). A plain scan batch ``(N, num_beams)`` becomes ``(N, k)``
    (or ``(N, 2k)``); a ``Dict(scan, ...)`` batch becomes ``Dict(latent, ...)`` with the other
    entries passed through.

    Latent samples (``output="sample"``) come from the object's own generator, which
    :meth:`seed` reseeds (the adapters call it with the seed given to ``reset``): a vector env
    has no single ``np_random`` of its own.

    Args:
        single_space: one sub-env's observation space (a scan ``Box`` or ``Dict(scan, ...)``).
        encoder, output, precision: as :class:`LatentObservation`.
        lidar: the sensor that made the scans.
        wrapper: the adapter's class name, for error messages and specs.
    """

    def __init__(
        self,
        single_space: gym.Space,
        *,
        encoder: Any,
        lidar: LidarConfig,
        output: LatentOutput = "mean",
        precision: str = "fp32",
        wrapper: str = "BatchedLatentObservation",
    ) -> None:
        _, others = split_scan_space(single_space, wrapper)
        self.is_dict = isinstance(single_space, spaces.Dict)
        self.pipeline = LatentPipeline(encoder, lidar, output, precision)
        self.single_observation_space: gym.Space = (
            spaces.Dict({"latent": self.pipeline.space, **others})
            if self.is_dict
            else self.pipeline.space
        )
        self.rng = np.random.default_rng()

    def seed(self, seed: int | None) -> None:
        """Reseed the latent samples' generator (``None``: keep drawing from the current one)."""
        if seed is not None:
            self.rng = np.random.default_rng([int(seed), LATENT_SAMPLES])

    def __call__(self, observations: Any) -> Any:
        """A batch of scan observations (array or dict of arrays) -> latent observations."""
        if not self.is_dict:
            return self.pipeline(observations, self.rng)
        out = {k: v for k, v in observations.items() if k != "scan"}
        out["latent"] = self.pipeline(observations["scan"], self.rng)
        return {key: out[key] for key in self.single_observation_space.spaces}  # its order

    def encode_each(self, observations: list[Any]) -> list[Any]:
        """Single observations (e.g. terminal ones) -> their latent observations, in one batch."""
        if self.is_dict:
            batch = {key: np.stack([o[key] for o in observations]) for key in observations[0]}
            encoded = self(batch)
            return [{k: v[j] for k, v in encoded.items()} for j in range(len(observations))]
        return list(self(np.stack(observations)))


class LatentVectorObservation(BatchObservationWrapper, gym.utils.RecordConstructorArgs):
    """:class:`LatentObservation` for a gymnasium vector env: one encoder call per step.

    Args:
        env: a vector env of scan (or ``Dict(scan=...)``) observations.
        encoder, output, precision: as :class:`LatentObservation`; ``"sample"`` draws from the
            wrapper's own generator, seeded by ``reset(seed=...)``.
        lidar: the sensor (default: read from the sub-envs' ``lidar`` attribute).
    """

    def __init__(
        self,
        env: gym.vector.VectorEnv,
        *,
        encoder: Any,
        output: LatentOutput = "mean",
        lidar: LidarConfig | None = None,
        precision: str = "fp32",
    ) -> None:
        name = type(self).__name__
        gym.utils.RecordConstructorArgs.__init__(
            self,
            encoder=UnrecordedEncoder.record(encoder, name),
            output=output,
            lidar=lidar,
            precision=precision,
        )
        super().__init__(env)
        self.batch = BatchedLatentObservation(
            env.single_observation_space,
            encoder=encoder,
            lidar=lidar or vector_env_lidar(env, name),
            output=output,
            precision=precision,
            wrapper=name,
        )
        self.pipeline = self.batch.pipeline
        self.single_observation_space = self.batch.single_observation_space
        self.observation_space = batch_space(self.single_observation_space, env.num_envs)

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        self.batch.seed(seed[0] if isinstance(seed, (list, tuple)) else seed)
        return super().reset(seed=seed, options=options)

    def observations(self, observations: Any) -> Any:
        return self.batch(observations)
