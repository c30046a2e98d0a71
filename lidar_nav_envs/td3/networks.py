"""Multi-layer perceptrons of several independent seeds, stacked along a leading dimension.

A :class:`StackedMLP` of ``stacks`` members holds, per layer, weights ``(stacks, in, out)`` and
biases ``(stacks, 1, out)``; its forward pass is one batched matmul per layer
(``torch.baddbmm``), so ``stacks`` networks cost about as much Python as one. Member ``k``
sees only its own inputs ``x[k]``: gradients, Adam moments and Polyak averages never mix
members. Initialisation is ``torch.nn.Linear``'s (uniform within ``1 / sqrt(fan_in)`` for
weights and biases), drawn per member from its own generator.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch


class StackedMLP:
    """ReLU hidden layers, a linear output; parameters carry a leading member dimension.

    Args:
        sizes: input, hidden and output widths, e.g. ``(10, 128, 128, 2)``.
        generators: one ``torch.Generator`` per member (its initial weights).
        device: where the parameters live.
    """

    def __init__(
        self,
        sizes: Sequence[int],
        generators: Sequence[torch.Generator],
        device: torch.device | str = "cpu",
    ) -> None:
        self.sizes = tuple(int(s) for s in sizes)
        self.stacks = len(generators)
        self.weights: list[torch.Tensor] = []
        self.biases: list[torch.Tensor] = []
        for fan_in, fan_out in zip(self.sizes[:-1], self.sizes[1:], strict=True):
            bound = 1.0 / fan_in**0.5
            weight = torch.empty(self.stacks, fan_in, fan_out)
            bias = torch.empty(self.stacks, 1, fan_out)
            for k, generator in enumerate(generators):
                # nn.Linear's order: the (out, in) weight matrix, then the bias.
                weight[k] = (torch.rand(fan_out, fan_in, generator=generator) * 2 - 1).T * bound
                bias[k, 0] = (torch.rand(fan_out, generator=generator) * 2 - 1) * bound
            self.weights.append(weight.to(device).requires_grad_())
            self.biases.append(bias.to(device).requires_grad_())

    @property
    def parameters(self) -> list[torch.Tensor]:
        return [p for pair in zip(self.weights, self.biases, strict=True) for p in pair]

    def forward(self, x: torch.Tensor, members: slice = slice(None), detach: bool = False):
        """``x`` ``(members, batch, in)`` -> ``(members, batch, out)``.

        ``members`` picks a contiguous range of members (their parameters are views);
        ``detach`` stops gradients into the parameters (they still flow into ``x``).
        """
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            if members != slice(None):
                weight, bias = weight[members], bias[members]
            if detach:
                weight, bias = weight.detach(), bias.detach()
            x = torch.baddbmm(bias, x, weight)
            if i < last:
                x = torch.relu(x)
        return x

    def copy(self) -> StackedMLP:
        """An independent copy (the target networks' start)."""
        twin = object.__new__(StackedMLP)
        twin.sizes, twin.stacks = self.sizes, self.stacks
        twin.weights = [w.detach().clone() for w in self.weights]
        twin.biases = [b.detach().clone() for b in self.biases]
        return twin

    def member_layers(self, member: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """One member's layers as ``torch.nn.Linear`` stores them: ``(out, in)``, ``(out,)``."""
        return [
            (w[member].detach().T.contiguous(), b[member, 0].detach().clone())
            for w, b in zip(self.weights, self.biases, strict=True)
        ]
