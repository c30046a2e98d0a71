"""TD3's networks and gradient updates for several seeds at once (stacked, see networks).

Per seed: an actor ``obs -> tanh(mlp) in [-1, 1]^2`` and twin critics ``(obs, action) -> Q``,
each with its target copy and Adam optimiser; critic update every step, actor and Polyak
update of all targets every ``policy_delay`` steps, target policy smoothing; exactly
stable-baselines3's ``TD3.train`` (losses summed over seeds, whose gradients stay separate).
The twin critics are one stack of ``2 * seeds`` members: member ``c * seeds + k`` is critic
``c`` of seed ``k``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from lidar_nav_envs.td3.config import TD3Config
from lidar_nav_envs.td3.networks import StackedMLP


@dataclass(frozen=True)
class Batches:
    """``updates`` minibatches per seed, ``(updates, seeds, batch, ...)`` float32 tensors.

    ``noise`` is the target policy smoothing noise, unclipped, already scaled by its std.
    """

    observations: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_observations: torch.Tensor
    dones: torch.Tensor
    noise: torch.Tensor


class StackedTD3:
    """The TD3 learners of ``len(generators)`` seeds.

    Args:
        observation_dim: features of the (flat) observation.
        action_dim: actions (2 for the lidar-nav envs).
        config: the hyper-parameters.
        generators: one torch generator per seed (initial weights).
        device: where the networks live.
    """

    def __init__(
        self,
        observation_dim: int,
        action_dim: int,
        config: TD3Config,
        generators: list[torch.Generator],
        device: torch.device | str = "cpu",
    ) -> None:
        self.config = config
        self.seeds = len(generators)
        self.device = torch.device(device)
        hidden = config.net_arch
        self.actor = StackedMLP((observation_dim, *hidden, action_dim), generators, device)
        critic_generators = [g for _ in range(2) for g in generators]
        self.critic = StackedMLP(
            (observation_dim + action_dim, *hidden, 1), critic_generators, device
        )
        self.actor_target = self.actor.copy()
        self.critic_target = self.critic.copy()
        self.actor_optimizer = torch.optim.Adam(
            self.actor.parameters, lr=config.learning_rate, fused=True
        )
        self.critic_optimizer = torch.optim.Adam(
            self.critic.parameters, lr=config.learning_rate, fused=True
        )
        self.updates = 0

    @torch.no_grad()
    def act(self, observations: np.ndarray) -> np.ndarray:
        """Deterministic scaled actions ``(seeds, n, action_dim)`` for ``(seeds, n, obs)``."""
        x = torch.as_tensor(observations, dtype=torch.float32, device=self.device)
        return torch.tanh(self.actor.forward(x)).cpu().numpy()

    def _twin_q(self, critic: StackedMLP, observations, actions) -> torch.Tensor:
        x = torch.cat([observations, actions], dim=-1).repeat(2, 1, 1)
        return critic.forward(x).view(2, self.seeds, -1, 1)

    def critic_loss(
        self,
        observations: torch.Tensor,
        actions: torch.Tensor,
        rewards: torch.Tensor,
        next_observations: torch.Tensor,
        dones: torch.Tensor,
        noise: torch.Tensor,
    ) -> torch.Tensor:
        """The twin critics' loss on one minibatch per seed (``(seeds, batch, ...)`` tensors as
        in :class:`Batches`), summed over seeds: per seed, SB3's sum over both critics of the
        batch-mean squared error to the smoothed, clipped double-Q target."""
        c = self.config
        with torch.no_grad():
            smoothing = noise.clamp(-c.target_noise_clip, c.target_noise_clip)
            next_actions = torch.tanh(self.actor_target.forward(next_observations)) + smoothing
            next_actions = next_actions.clamp(-1, 1)
            next_q = self._twin_q(self.critic_target, next_observations, next_actions).amin(dim=0)
            target = rewards + (1 - dones) * c.gamma * next_q
        q = self._twin_q(self.critic, observations, actions)
        return (q - target).square().mean(dim=(2, 3)).sum()

    def train(self, batches: Batches) -> None:
        """One gradient update per leading index of ``batches`` (for every seed)."""
        c = self.config
        for u in range(batches.observations.shape[0]):
            self.updates += 1
            obs = batches.observations[u]
            critic_loss = self.critic_loss(
                obs,
                batches.actions[u],
                batches.rewards[u],
                batches.next_observations[u],
                batches.dones[u],
                batches.noise[u],
            )
            self.critic_optimizer.zero_grad(set_to_none=True)
            critic_loss.backward()
            self.critic_optimizer.step()
            if self.updates % c.policy_delay == 0:
                policy = torch.tanh(self.actor.forward(obs))
                q1 = self.critic.forward(
                    torch.cat([obs, policy], dim=-1), slice(0, self.seeds), detach=True
                )
                actor_loss = -q1.mean(dim=(1, 2)).sum()
                self.actor_optimizer.zero_grad(set_to_none=True)
                actor_loss.backward()
                self.actor_optimizer.step()
                self._polyak()

    @torch.no_grad()
    def _polyak(self) -> None:
        tau = self.config.tau
        for online, target in ((self.critic, self.critic_target), (self.actor, self.actor_target)):
            # target <- (1 - tau) * target + tau * online, one kernel per parameter list
            torch._foreach_lerp_(target.parameters, online.parameters, tau)

    # -- checkpoints ------------------------------------------------------------------------

    def tensors(self) -> dict[str, torch.Tensor]:
        """Everything that a resumed run needs: weights, targets, Adam moments and steps."""
        out: dict[str, torch.Tensor] = {}
        for name, net in self._networks().items():
            for i, p in enumerate(net.parameters):
                out[f"{name}.{i}"] = p.detach()
        for name, optimizer in self._optimizers().items():
            for i, p in enumerate(optimizer.param_groups[0]["params"]):
                state = optimizer.state.get(p)
                if state:
                    out[f"{name}.{i}.exp_avg"] = state["exp_avg"]
                    out[f"{name}.{i}.exp_avg_sq"] = state["exp_avg_sq"]
                    out[f"{name}.{i}.step"] = torch.as_tensor(state["step"]).reshape(1)
        out["updates"] = torch.tensor([self.updates], dtype=torch.int64)
        return out

    @torch.no_grad()
    def load_tensors(self, tensors: dict[str, torch.Tensor]) -> None:
        """Restore what :meth:`tensors` gave (shapes must match)."""
        for name, net in self._networks().items():
            for i, p in enumerate(net.parameters):
                p.copy_(tensors[f"{name}.{i}"])
        for name, optimizer in self._optimizers().items():
            for i, p in enumerate(optimizer.param_groups[0]["params"]):
                if f"{name}.{i}.step" in tensors:
                    optimizer.state[p] = {
                        # fused Adam keeps its step count as a float32 tensor beside the weights
                        "step": tensors[f"{name}.{i}.step"]
                        .reshape(())
                        .to(device=p.device, dtype=torch.float32),
                        "exp_avg": tensors[f"{name}.{i}.exp_avg"].clone().to(p.device),
                        "exp_avg_sq": tensors[f"{name}.{i}.exp_avg_sq"].clone().to(p.device),
                    }
        self.updates = int(tensors["updates"][0])

    def _networks(self) -> dict[str, StackedMLP]:
        return {
            "actor": self.actor,
            "critic": self.critic,
            "actor_target": self.actor_target,
            "critic_target": self.critic_target,
        }

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"actor_adam": self.actor_optimizer, "critic_adam": self.critic_optimizer}
