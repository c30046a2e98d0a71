"""The range VAE baseline: 1D convolutions over the range vector, after Pfeiffer et al. 2017.

:class:`RangeVAE` is the paper's range VAE baseline (section "Reconstruction Error"): 1D
convolutions with circular padding over the normalised range vector, invalid beams replaced by
the average of their nearest valid neighbours (:func:`fill_invalid_ranges_torch`), an
independent Gaussian per beam as the decoder.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.models.vae import VAE, reparameterize

__all__ = ["BEAM_COUNT_MULTIPLE", "BEAM_MIN_STD", "RangeVAE", "fill_invalid_ranges_torch"]

BEAM_MIN_STD = 1e-3
"""Added to ``softplus(.)`` of :class:`RangeVAE`'s per-beam std (normalised range units)."""


BEAM_COUNT_MULTIPLE = 72
""":class:`RangeVAE` downsamples the scan by 3 * 2 * 2 * 2 * 3; other beam counts are padded."""


_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def fill_invalid_ranges_torch(ranges: Tensor, max_range: float, full_circle: bool) -> Tensor:
    """Torch twin of :func:`lidar_nav_envs.preprocessing.fill_invalid_ranges` (``"interpolate"``).

    A beam is invalid when its range is not finite, ``<= 0`` (``INVALID_RANGE``) or above
    ``max_range``; it becomes the average of the nearest valid beam before and after it (around
    the circle when ``full_circle``; at the ends of a partial field of view the one valid
    neighbour). A scan without any valid beam becomes ``max_range`` everywhere.

    Args:
        ranges: ``(N, num_beams)`` ranges in metres (any float dtype, any device).
        max_range: the longest valid range (metres).
        full_circle: whether the last beam neighbours the first.

    Returns:
        Tensor of the input's shape and dtype, in metres.
    """
    beams = ranges.shape[-1]
    valid = (ranges > 0.0) & (ranges <= max_range)  # False for NaN; +inf is above max_range
    index = torch.arange(beams, device=ranges.device).expand_as(ranges)
    before = _running_max(torch.where(valid, index, -1))
    after = -_running_max(-torch.where(valid, index, beams).flip(-1)).flip(-1)
    if full_circle:  # wrap: the last valid beam precedes the first ones, and vice versa
        before = torch.where(before < 0, before[..., -1:], before)
        after = torch.where(after >= beams, after[..., :1], after)
    has_before, has_after = before >= 0, after < beams
    zero = ranges.new_zeros(())
    value_before = ranges.gather(-1, before.clamp(0, beams - 1))
    value_after = ranges.gather(-1, after.clamp(0, beams - 1))
    total = torch.where(has_before, value_before, zero) + torch.where(has_after, value_after, zero)
    count = has_before.to(ranges.dtype) + has_after.to(ranges.dtype)
    neighbours = torch.where(
        count > 0, total / count.clamp(min=1.0), ranges.new_full((), max_range)
    )
    return torch.where(valid, ranges, neighbours)


def _running_max(x: Tensor) -> Tensor:
    """``x.cummax(-1).values``; while ``torch.export`` traces (ONNX has no CumMax, so
    ``lidar-nav export-policy`` could not export it) the same as ``log2(n)`` shifted maxima."""
    if not torch.compiler.is_exporting():
        return x.cummax(dim=-1).values
    shift = 1
    while shift < x.shape[-1]:
        x = torch.maximum(x, F.pad(x[..., :-shift], (shift, 0), value=-(2**31)))
        shift *= 2
    return x


class RangeVAE(VAE):
    """The range VAE baseline: 1D convolutions over the scan, after Pfeiffer et al. 2017.

    The paper's section "Reconstruction Error": the encoder of Pfeiffer et al. ("From
    perception to decision", 1D convolutions over the range vector) extended by a generative
    model giving a Gaussian per beam, the layout of the image VAE with filter numbers, kernel
    sizes and strides adapted to the 1D scan, CIRCULAR padding in the convolutions, the scan
    normalised by ``max_range`` and invalid beams replaced by the average of their valid
    neighbours. The exact layers are this project's choice (the paper gives none):

    Input: ``(N, num_beams)`` raw ranges in metres, ``0.0`` = no return, as the env emits. In
    :meth:`prepare`, invalid beams (``<= 0``, not finite, above ``max_range``) are filled by
    :func:`fill_invalid_ranges_torch` (equal to
    :func:`~lidar_nav_envs.preprocessing.fill_invalid_ranges`) and the scan divided by
    ``max_range`` into ``[0, 1]``.

    Every encoder convolution has a batch normalisation on its input, as in the image VAE.
    Padding is 'same'-style (``(kernel - 1) / 2``) and circular when ``full_circle`` (the last
    beam neighbours the first), else replicated. Lengths for ``num_beams = 1080``, ``k =
    latent_dim`` (channels x beams):

    ==========================================================  ========
    Encoder layer                                               output
    ==========================================================  ========
    input: normalised, filled scan                              1 x 1080
    BatchNorm1d(1), Conv1d(1->32, kernel 7, stride 3), ReLU     32 x 360
    MaxPool1d(2)                                                32 x 180
    BatchNorm1d(32), Conv1d(32->32, kernel 5, stride 2), ReLU   32 x 90
    BatchNorm1d(32), Conv1d(32->64, kernel 3, stride 1), ReLU   64 x 90
    AvgPool1d(2)                                                64 x 45
    BatchNorm1d(64), Conv1d(64->128, kernel 3, stride 3), ReLU  128 x 15
    BatchNorm1d(128), Conv1d(128->128, kernel 3), ReLU          128 x 15
    Flatten                                                     1920
    Linear(1920->256), ReLU                                     256
    Linear(256->2k): mean, softplus(.) + 1e-4 = std             2k
    ==========================================================  ========

    The decoder mirrors it with nearest-neighbour upsampling by each downsampling factor
    followed by a circular convolution ("resize-convolution"): ``ConvTranspose1d`` has no
    circular padding in torch, and this keeps the decoder equivariant to rotating the scan
    (up to the upsampling factor) as the encoder is.

    ==========================================================  ========
    Decoder layer                                               output
    ==========================================================  ========
    input: latent sample z                                      k
    Linear(k->256), ReLU                                        256
    Linear(256->1920), ReLU, reshape                            128 x 15
    Upsample(x3), Conv1d(128->128, kernel 3), ReLU              128 x 45
    Upsample(x2), Conv1d(128->64, kernel 3), ReLU               64 x 90
    Upsample(x2), Conv1d(64->32, kernel 5), ReLU                32 x 180
    Upsample(x2), Conv1d(32->32, kernel 3), ReLU                32 x 360
    Upsample(x3), Conv1d(32->32, kernel 7), ReLU                32 x 1080
    Conv1d(32->2, kernel 3): per beam mean and std parameters   2 x 1080
    ==========================================================  ========

    Per beam, the decoder's Gaussian over the NORMALISED range has mean ``sigmoid(channel 0)``
    (in ``(0, 1)``, as the filled targets are) and std ``softplus(channel 1) + 1e-3``.

    Parameters for ``k = 16``, 1080 beams: encoder 586,114 (convolutions 85,600, batch norms
    514, dense 491,776 + 8,224), decoder 592,482 (dense 4,352 + 493,440, convolutions 94,690),
    total 1,178,596.

    Args:
        latent_dim: ``k``, the latent size.
        num_beams: beams per scan. The encoder downsamples by ``3 * 2 * 2 * 2 * 3 = 72``; other
            counts are padded to the next multiple of 72 (half the extra beams on each side:
            wrapped around for a full circle, repeated edge values otherwise) and the decoder's
            output is cropped back, so e.g. a 180-beam front scan works (padded to 216).
        max_range: metres; longer ranges are invalid, and ranges are divided by it.
        full_circle: whether the scan covers 360 degrees (circular padding and wrap-around
            filling), else replicate padding and one-sided filling at the ends.

    Raises:
        ValueError: an argument is out of range.
    """

    architecture: ClassVar[str] = "range-vae"
    input_kind: ClassVar[str] = "ranges"

    def __init__(
        self,
        latent_dim: int = 16,
        num_beams: int = 1080,
        max_range: float = 10.0,
        full_circle: bool = True,
    ) -> None:
        super().__init__()
        name = type(self).__name__
        check_integer(name, "latent_dim", latent_dim, low=1, high=65536)
        check_integer(name, "num_beams", num_beams, low=1, high=16384)
        check_number(name, "max_range", max_range, low=0.0, high=1000.0, low_inclusive=False)
        if not isinstance(full_circle, bool):
            raise TypeError(f"{name}.full_circle must be a bool, got {full_circle!r}")
        self.latent_dim = int(latent_dim)
        self.num_beams = int(num_beams)
        self.max_range = float(max_range)
        self.full_circle = full_circle
        cells = math.ceil(num_beams / BEAM_COUNT_MULTIPLE)  # 15 for 1080
        extra = cells * BEAM_COUNT_MULTIPLE - num_beams
        self._pad = (extra // 2, extra - extra // 2)
        flat = 128 * cells
        mode = "circular" if full_circle else "replicate"

        def conv(c_in: int, c_out: int, kernel: int, stride: int = 1) -> nn.Conv1d:
            return nn.Conv1d(
                c_in, c_out, kernel, stride=stride, padding=kernel // 2, padding_mode=mode
            )

        def down(c_in: int, c_out: int, kernel: int, stride: int) -> list[nn.Module]:
            return [nn.BatchNorm1d(c_in), conv(c_in, c_out, kernel, stride), nn.ReLU()]

        def up(factor: int, c_in: int, c_out: int, kernel: int) -> list[nn.Module]:
            return [nn.Upsample(scale_factor=factor, mode="nearest"), conv(c_in, c_out, kernel)]

        self.encoder = nn.Sequential(
            *down(1, 32, 7, 3),
            nn.MaxPool1d(2),
            *down(32, 32, 5, 2),
            *down(32, 64, 3, 1),
            nn.AvgPool1d(2),
            *down(64, 128, 3, 3),
            *down(128, 128, 3, 1),
            nn.Flatten(),
            nn.Linear(flat, 256),
            nn.ReLU(),
            nn.Linear(256, 2 * self.latent_dim),
        )
        self.decoder = nn.Sequential(
            nn.Linear(self.latent_dim, 256),
            nn.ReLU(),
            nn.Linear(256, flat),
            nn.ReLU(),
            nn.Unflatten(1, (128, cells)),
            *up(3, 128, 128, 3),
            nn.ReLU(),
            *up(2, 128, 64, 3),
            nn.ReLU(),
            *up(2, 64, 32, 5),
            nn.ReLU(),
            *up(2, 32, 32, 3),
            nn.ReLU(),
            *up(3, 32, 32, 7),
            nn.ReLU(),
            conv(32, 2, 3),
        )

    def prepare(self, x: Tensor) -> Tensor:
        """``x``: ``(N, num_beams)`` ranges in metres -> filled, normalised ``(N, num_beams)``."""
        if x.ndim != 2 or x.shape[1] != self.num_beams:
            raise ValueError(
                f"{type(self).__name__} takes scans of shape (N, {self.num_beams}), got "
                f"{tuple(x.shape)}"
            )
        filled = fill_invalid_ranges_torch(
            x.to(self._float_dtype()), self.max_range, self.full_circle
        )
        return filled / self.max_range

    def encoder_input(self, target: Tensor) -> Tensor:
        x = target.unsqueeze(1)
        if any(self._pad):
            left, right = self._pad
            index = torch.arange(-left, self.num_beams + right, device=x.device)
            index = (
                index % self.num_beams if self.full_circle else index.clamp(0, self.num_beams - 1)
            )
            x = x.index_select(-1, index)
        return x

    def decode(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """Per-beam Gaussian ``(beam_mean, beam_std)`` over the NORMALISED range, for ``z (N, k)``.

        Each float32 ``(N, num_beams)``: ``beam_mean`` in ``(0, 1)``, ``beam_std >= 1e-3``.
        Multiply by ``max_range`` for metres.
        """
        out = self.decoder(z).float()
        if any(self._pad):
            out = out[..., self._pad[0] : self._pad[0] + self.num_beams]
        return torch.sigmoid(out[:, 0]), F.softplus(out[:, 1]) + BEAM_MIN_STD

    def decoder_params(self, z: Tensor) -> tuple[Tensor, ...]:
        return self.decode(z)

    def reconstruct_ranges(
        self, z: Tensor, sample: bool = False, generator: torch.Generator | None = None
    ) -> Tensor:
        """Reconstructed scans in metres, float32 ``(N, num_beams)``.

        ``sample=False``: the decoder's mean. ``sample=True``: one draw per beam (``eps`` from
        ``generator``), not clipped: a value ``<= 0`` or above ``max_range`` is an invalid beam
        to :func:`~lidar_nav_envs.preprocessing.occupancy_images`, as for a real scan.
        """
        beam_mean, beam_std = self.decode(z)
        ranges = reparameterize(beam_mean, beam_std, generator) if sample else beam_mean
        return ranges * self.max_range

    def reconstruction_log_likelihood(
        self, recon: tuple[Tensor, ...], target: Tensor, weights: Tensor | None = None
    ) -> Tensor:
        """Gaussian ``log p(scan | z)`` over normalised ranges, summed over beams: ``(N,)`` nats.

        ``weights`` (the target's shape) multiplies each beam's term before the sum.
        """
        beam_mean, beam_std = (part.float() for part in recon)
        z_score = (target.float() - beam_mean) / beam_std
        per_beam = -0.5 * z_score.square() - beam_std.log() - _LOG_SQRT_2PI
        if weights is not None:
            per_beam = per_beam * weights.float()
        return per_beam.sum(dim=-1)

    def config(self) -> dict[str, Any]:
        return {
            "latent_dim": self.latent_dim,
            "num_beams": self.num_beams,
            "max_range": self.max_range,
            "full_circle": self.full_circle,
        }
