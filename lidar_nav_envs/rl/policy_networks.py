"""The torch modules of a loaded agent (imports torch): observation tensors -> actions in metres.

- :class:`StackMemberActor`: one seed's actor of the batched engine (its layers taken out of the
  stack), on the observation flattened as the engine flattens it
  (:class:`~lidar_nav_envs.td3.ObservationBatcher`: a ``Dict``'s entries in key order).
- :class:`SB3Actor`: stable-baselines3's TD3 actor (its own preprocessing and features
  extractor), its ``[-1, 1]`` output unscaled to the action box as ``policy.predict`` does.

Both take what :meth:`lidar_nav_envs.rl.AgentPolicy.act` passes: a tensor ``(N, *shape)`` for a
``Box`` observation or a dict of them for a ``Dict``, and return float32 ``(N, 2)`` targets in
metres in the robot frame (x forward).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn


class StackMemberActor(nn.Module):
    """``tanh(mlp(flat observation)) * action_scale``: the engine's deterministic actor.

    Args:
        weights: each layer's weight as the stack stores one member's, ``(in, out)``.
        biases: each layer's bias, ``(1, out)``.
        keys: the ``Dict`` observation's keys in the order the engine concatenated them
            (``None``: a ``Box`` observation, flattened).
        action_scale: the action box's half-width per dimension (metres).
    """

    def __init__(
        self,
        *,
        weights: Sequence[Tensor],
        biases: Sequence[Tensor],
        keys: tuple[str, ...] | None,
        action_scale: np.ndarray,
    ) -> None:
        super().__init__()
        self.keys = keys
        self.weights = nn.ParameterList(
            nn.Parameter(w.detach().float().clone(), requires_grad=False) for w in weights
        )
        self.biases = nn.ParameterList(
            nn.Parameter(b.detach().float().reshape(1, -1).clone(), requires_grad=False)
            for b in biases
        )
        self.register_buffer("action_scale", torch.as_tensor(action_scale, dtype=torch.float32))
        self.in_features = int(weights[0].shape[0])

    def features(self, observation: Tensor | dict[str, Tensor]) -> Tensor:
        """The engine's network input ``(N, features)`` float32 of an observation batch."""
        if self.keys is None:
            return observation.reshape(observation.shape[0], -1).float()
        parts = [observation[k] for k in self.keys]
        return torch.cat([p.reshape(p.shape[0], -1).float() for p in parts], dim=1)

    def forward(self, observation: Tensor | dict[str, Tensor]) -> Tensor:
        x = self.features(observation)
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.addmm(bias, x, weight)  # the engine's baddbmm, for one member
            if i < last:
                x = torch.relu(x)
        return torch.tanh(x) * self.action_scale


class SB3Actor(nn.Module):
    """stable-baselines3's TD3 actor of ``policy``, its output unscaled to the action box.

    Args:
        policy: a stable-baselines3 ``TD3Policy`` (its actor and action space are used).
    """

    def __init__(self, policy: Any) -> None:
        super().__init__()
        self.actor = policy.actor
        space = policy.action_space
        self.register_buffer("low", torch.as_tensor(space.low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(space.high, dtype=torch.float32))

    def forward(self, observation: Tensor | dict[str, Tensor]) -> Tensor:
        scaled = self.actor(observation)
        # policy.predict's unscale_action, in the same float32 operations
        return self.low + (0.5 * (scaled + 1.0) * (self.high - self.low))


class EncoderMean(nn.Module):
    """A VAE encoder's posterior mean: scans ``(N, num_beams)`` in metres (a range VAE, which
    fills invalid beams and normalises inside) or images ``(N, 1, size, size)`` of 0/1."""

    def __init__(self, vae: nn.Module) -> None:
        super().__init__()
        self.vae = vae

    def forward(self, x: Tensor) -> Tensor:
        return self.vae.encode(x)[0]


class FilledRanges(nn.Module):
    """:class:`~lidar_nav_envs.wrappers.RangesObservation` in torch: scans ``(N, num_beams)``
    in metres -> invalid beams interpolated, divided by ``max_range`` (metres)."""

    def __init__(self, max_range: float, full_circle: bool) -> None:
        super().__init__()
        self.max_range, self.full_circle = float(max_range), bool(full_circle)

    def forward(self, x: Tensor) -> Tensor:
        from lidar_nav_envs.models.range_vae import fill_invalid_ranges_torch

        filled = fill_invalid_ranges_torch(x, self.max_range, self.full_circle)
        return filled * np.float32(1.0 / self.max_range)


class ImageAsObserved(nn.Module):
    """Occupancy images of 0/1 -> the env's image observation (0/255, as float)."""

    def forward(self, x: Tensor) -> Tensor:
        return x * 255.0


class SensorPolicy(nn.Module):
    """The whole policy from what a robot measures: ``(sensor input[, goal]) -> action``.

    Args:
        observe: the sensor input (scan in metres or occupancy image) -> the observation entry
            the agent reads (a latent, filled ranges, the scan, the image).
        network: the agent's :class:`StackMemberActor` or :class:`SB3Actor`.
        key: that entry's key in a ``Dict`` observation beside ``"goal"`` (``None``: a ``Box``).
    """

    def __init__(self, observe: nn.Module, network: nn.Module, key: str | None) -> None:
        super().__init__()
        self.observe, self.network, self.key = observe, network, key

    def forward(self, x: Tensor, goal: Tensor | None = None) -> Tensor:
        entry = self.observe(x)
        if self.key is None:
            return self.network(entry)
        return self.network({self.key: entry, "goal": goal})
