"""Layers of the image VAE.

:class:`ConvTranspose2dSummedBiasGrad`, the image VAE's transposed convolution, computes its bias
gradient as a plain sum: torch's layer with the same function, parameters and gradients, faster on
the CPU (``speed/vae_training_speed.py``, "lean layers"). :class:`CoordinateChannels` appends each
pixel's position as two channels (the coordinate-channel variant of the image VAE).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["ConvTranspose2dSummedBiasGrad", "CoordinateChannels"]


class _ConvTranspose2dSummedBiasGrad(torch.autograd.Function):
    """``conv_transpose2d`` with its bias gradient computed as a plain sum (CPU training only).

    The forward is torch's own (bias fused into the convolution); the backward asks
    ``aten.convolution_backward`` for the input and weight gradients only and sums the output
    gradient for the bias. Under CPU autocast the inputs are cast to the autocast dtype here,
    as autocast would cast them for ``conv_transpose2d``, so backward sees the tensors forward
    used; autograd casts the gradients back to the parameters' dtype.
    """

    @staticmethod
    def forward(ctx, x, weight, bias, stride, padding, output_padding, groups, dilation):
        if torch.is_autocast_enabled("cpu"):
            dtype = torch.get_autocast_dtype("cpu")
            x, weight, bias = x.to(dtype), weight.to(dtype), bias.to(dtype)
        with torch.autocast("cpu", enabled=False):
            out = F.conv_transpose2d(
                x, weight, bias, stride, padding, output_padding, groups, dilation
            )
        ctx.save_for_backward(x, weight)
        ctx.settings = (stride, padding, dilation, output_padding, groups)
        return out

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad):
        x, weight = ctx.saved_tensors
        stride, padding, dilation, output_padding, groups = ctx.settings
        needs_x, needs_weight, needs_bias = ctx.needs_input_grad[:3]
        grad_x, grad_weight, _ = torch.ops.aten.convolution_backward(
            grad, x, weight, None, stride, padding, dilation, True, output_padding, groups,
            [needs_x, needs_weight, False],
        )  # fmt: skip
        grad_bias = grad.sum(dim=(0, 2, 3)) if needs_bias else None
        return grad_x, grad_weight, grad_bias, None, None, None, None, None


class ConvTranspose2dSummedBiasGrad(nn.ConvTranspose2d):
    """:class:`torch.nn.ConvTranspose2d` whose CPU training computes the bias gradient as a sum.

    The same parameters, state-dict keys, outputs and gradients as the stock layer; only the
    backward is split differently. Why: on the CPU, for bfloat16 channels-last inputs, torch
    2.13 computes the bias gradient inside a transposed convolution's backward about three times
    slower than the convolution's own gradients (the image VAE's 160 -> 320 layer, batch 32:
    380 ms with the bias gradient, 124 ms without, 16 ms for the bias gradient as a sum). Other
    devices, inference and bias-free layers take the stock path.
    ``speed/vae_training_speed.py`` measures the effect ("lean layers");
    ``tests/test_models.py`` checks outputs and gradients against the stock layer.
    """

    def forward(self, input: Tensor, output_size: list[int] | None = None) -> Tensor:
        output_padding = self._output_padding(
            input, output_size, self.stride, self.padding, self.kernel_size, 2, self.dilation
        )
        if input.device.type != "cpu" or self.bias is None or not torch.is_grad_enabled():
            return F.conv_transpose2d(
                input, self.weight, self.bias, self.stride, self.padding, output_padding,
                self.groups, self.dilation,
            )  # fmt: skip
        return _ConvTranspose2dSummedBiasGrad.apply(
            input, self.weight, self.bias, list(self.stride), list(self.padding),
            list(output_padding), self.groups, list(self.dilation),
        )  # fmt: skip


class CoordinateChannels(nn.Module):
    """Appends two channels to a ``(N, C, H, W)`` feature map: each pixel's column and row.

    Output ``(N, C + 2, H, W)``: channel ``C`` is the column position and ``C + 1`` the row
    position, both scaled linearly to ``[-1, 1]`` from the first to the last column (row) of
    the map, whatever its size (Liu et al., 2018, "An intriguing failing of convolutional
    neural networks and the CoordConv solution"). A convolution after it can compare a
    feature with where it is, which a plain convolution, equivariant to translation, cannot:
    a decoder told *where* a small object is can then draw it *there*. No parameters; the
    input's dtype, device and memory format are kept.
    """

    def forward(self, x: Tensor) -> Tensor:
        if x.ndim != 4:
            raise ValueError(f"CoordinateChannels takes (N, C, H, W) maps, got {tuple(x.shape)}")
        n, _, h, w = x.shape
        columns = torch.linspace(-1.0, 1.0, w, dtype=x.dtype, device=x.device)
        rows = torch.linspace(-1.0, 1.0, h, dtype=x.dtype, device=x.device)
        grid = torch.stack((columns.view(1, w).expand(h, w), rows.view(h, 1).expand(h, w))).expand(
            n, 2, h, w
        )
        out = torch.cat((x, grid), dim=1)
        if x.is_contiguous(memory_format=torch.channels_last) and not x.is_contiguous():
            out = out.contiguous(memory_format=torch.channels_last)
        return out
