"""stable-baselines3 faces of the package's pieces: a latent ``VecEnv`` wrapper, an encoder policy.

This module imports stable-baselines3 and torch when imported; :mod:`lidar_nav_envs.rl` imports
it only when it builds a vector env or an agent, so that importing ``rl`` stays light.

- :class:`VecLatentObservation`: the SB3 ``VecEnv`` adapter of
  :class:`~lidar_nav_envs.wrappers.BatchedLatentObservation` (the same batched encoding as the
  gymnasium :class:`~lidar_nav_envs.wrappers.LatentVectorObservation`; the name follows SB3's
  ``Vec*`` wrappers).
- :class:`StepCallback`: calls a function with the step count after every vector step (how
  :func:`lidar_nav_envs.rl.train_agent` evaluates at epoch ends).
- :class:`UntrainedEncoderExtractor`: an untrained VAE encoder as the policy's features
  extractor, trained end to end by TD3 (the ``"range-encoder"`` and ``"image-encoder"`` agents).
- :class:`AgentEncoder`: the encoder such an agent learned, as an encoder of the package's
  protocol (what ``lidar-nav bench-encoders`` scores when given the agent's run folder).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import VecEnvWrapper

from lidar_nav_envs.wrappers import BatchedLatentObservation
from lidar_nav_envs.wrappers.latent import LatentOutput, vector_env_lidar

EncoderKind = Literal["ranges", "image"]
"""The input an untrained encoder reads: the scan (range VAE) or the occupancy image."""


class VecLatentObservation(VecEnvWrapper):
    """An SB3 vector env of scans (or ``Dict(scan, goal)``) -> encoder latents, one batch per
    step (terminal observations included).

    Args:
        venv: the SB3 vector env.
        encoder: as :class:`~lidar_nav_envs.wrappers.LatentObservation`.
        output: ``"mean"`` (default), ``"sample"`` or ``"mean_std"``.
        precision: ``"fp32"`` or ``"bf16"`` for torch encoders.
        seed: seeds the latent samples' generator (``output="sample"``); ``venv.seed(s)``
            reseeds it with ``s``.
    """

    def __init__(
        self,
        venv,
        *,
        encoder: Any,
        output: LatentOutput = "mean",
        precision: str = "fp32",
        seed: int = 0,
    ) -> None:
        name = type(self).__name__
        self.batch = BatchedLatentObservation(
            venv.observation_space,
            encoder=encoder,
            lidar=vector_env_lidar(venv, name),
            output=output,
            precision=precision,
            wrapper=name,
        )
        self.batch.seed(seed)
        self.pipeline = self.batch.pipeline
        super().__init__(venv, observation_space=self.batch.single_observation_space)

    def seed(self, seed: int | None = None):
        self.batch.seed(seed)
        return self.venv.seed(seed)

    def reset(self):
        return self.batch(self.venv.reset())

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        finished = [i for i, info in enumerate(infos) if "terminal_observation" in info]
        if finished:
            encoded = self.batch.encode_each([infos[i]["terminal_observation"] for i in finished])
            for i, latent in zip(finished, encoded, strict=True):
                infos[i]["terminal_observation"] = latent
        return self.batch(observations), rewards, dones, infos


class StepCallback(BaseCallback):
    """Calls ``on_step(num_timesteps)`` after every vector step; training stops when it returns
    ``False``."""

    def __init__(self, on_step: Callable[[int], bool]) -> None:
        super().__init__()
        self.after_step = on_step  # (BaseCallback.on_step is SB3's own hook)

    def _on_step(self) -> bool:
        return bool(self.after_step(int(self.model.num_timesteps)))


ENCODER_KINDS: tuple[EncoderKind, ...] = ("ranges", "image")


class UntrainedEncoderExtractor(BaseFeaturesExtractor):
    """The posterior mean of an untrained VAE encoder, trained end to end by TD3.

    Args:
        observation_space: the env's space: the scan (``kind="ranges"``), the occupancy image
            (``kind="image"``, uint8), or a ``Dict`` of one of them and ``goal``, which is
            appended to the encoder's output.
        kind: ``"ranges"`` (the range VAE's encoder on the scan, metres) or ``"image"`` (the
            image VAE's encoder on the occupancy image).
        latent_dim: the encoder's output size.
        num_beams, max_range: the lidar's (for ``"ranges"``), metres.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        kind: EncoderKind,
        latent_dim: int,
        num_beams: int = 1080,
        max_range: float = 10.0,
    ) -> None:
        if kind not in ENCODER_KINDS:
            raise ValueError(f"kind must be one of {ENCODER_KINDS}, got {kind!r}")
        self.input_key = None
        goal_dim = 0
        if isinstance(observation_space, gym.spaces.Dict):
            self.input_key = "image" if kind == "image" else "scan"
            goal_dim = int(np.prod(observation_space["goal"].shape))
        super().__init__(observation_space, features_dim=latent_dim + goal_dim)
        from lidar_nav_envs.models import ImageVAE, RangeVAE

        self.kind = kind
        if kind == "ranges":
            self.vae = RangeVAE(latent_dim=latent_dim, num_beams=num_beams, max_range=max_range)
        else:
            self.vae = ImageVAE(latent_dim=latent_dim)
        self.vae.decoder = torch.nn.Identity()  # only the encoder is used

    def forward(self, observations):
        goal = None
        if self.input_key is not None:
            goal = observations["goal"].flatten(1)
            observations = observations[self.input_key]
        if self.kind == "image":
            observations = observations / 255.0  # uint8 image -> {0, 1}
        mean, _ = self.vae.encode(observations)
        return mean if goal is None else torch.cat([mean, goal.to(mean.dtype)], dim=1)


class AgentEncoder(torch.nn.Module):
    """The encoder half of a VAE with no decoder, as an encoder of the package's protocol.

    What an end-to-end agent learned (:func:`lidar_nav_envs.rl.load_agent_encoder`: its actor's
    :class:`UntrainedEncoderExtractor`), or an untrained one as the reference it started from.
    ``encode(x) -> (mean, std)`` is the posterior mean the actor reads (without the goal, where
    the agent observed one) and the VAE head's std; it shares the given module's weights. Having
    no decoder, a benchmark scores what it carries, not what it reconstructs.

    Args:
        vae: an :class:`~lidar_nav_envs.models.ImageVAE` or
            :class:`~lidar_nav_envs.models.RangeVAE` (its decoder is not used).
        metadata: where it came from (``name``, and e.g. ``run_dir``, ``steps``), as
            ``.metadata``; ``name`` labels it in benchmark tables.
    """

    def __init__(self, vae: torch.nn.Module, metadata: dict[str, Any]) -> None:
        super().__init__()
        self.vae = vae
        self.input_kind = vae.input_kind
        self.latent_dim = int(vae.latent_dim)
        if self.input_kind == "ranges":
            self.num_beams = int(vae.num_beams)
        self.metadata = dict(metadata)
        self.name = str(metadata.get("name", "agent-encoder"))

    def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior mean and std of ``x`` (ranges in metres, or 0/1 float images)."""
        return self.vae.encode(x)


__all__ = [
    "ENCODER_KINDS",
    "AgentEncoder",
    "StepCallback",
    "UntrainedEncoderExtractor",
    "VecLatentObservation",
]
