"""The paper's variational autoencoders: the occupancy-image VAE and the range VAE baseline.

Both encode into a diagonal Gaussian posterior ``q(z|x) = N(mean, diag(std^2))`` over a
``latent_dim = k`` dimensional latent with a standard normal prior, and follow the encoder
protocol of :mod:`lidar_nav_envs.encoders` (``input_kind``, ``latent_dim``,
``encode(x) -> (mean, std)``), so :class:`~lidar_nav_envs.wrappers.LatentObservation` takes them
directly.

- :class:`ImageVAE`: the paper's Table "Network architecture": a 2D CNN over the binary
  ``320 x 320`` local occupancy image, an independent Bernoulli per pixel as the decoder.
- :class:`RangeVAE`: the range VAE baseline (section "Reconstruction Error", after Pfeiffer et
  al. 2017): 1D convolutions with circular padding over the normalised range vector, invalid
  beams replaced by the average of their nearest valid neighbours, an independent Gaussian per
  beam as the decoder.

Training minimises :func:`negative_elbo`, the paper's Eq. 1 negated (with Higgins et al.'s
``beta``). :func:`build_model` rebuilds a model from the ``architecture`` name and the params
:meth:`VAE.config` returns (the JSON sidecar of a bundled model).

Posterior parametrisation: the encoder's last dense layer has ``2k`` outputs; the first ``k``
are the mean, the next ``k`` pass through ``softplus`` and get :data:`POSTERIOR_MIN_STD`
(``1e-4``) added, so ``std > 0`` always and ``log(std)`` in the KL term stays finite.

Mixed precision and memory format: both models run under
``torch.autocast(device_type, dtype=torch.bfloat16)`` and (the image VAE) with
``model.to(memory_format=torch.channels_last)`` and a channels-last input. The posterior's
mean and std, the decoder's distribution parameters and every loss term are computed in
float32 whatever the autocast state. The image VAE's transposed convolutions compute their bias
gradient as a plain sum (:class:`ConvTranspose2dSummedBiasGrad`) and its first ReLU follows the
max pooling: the same function, parameters and gradients as the paper's layers, faster on the
CPU (``speed/vae_training_speed.py``, "lean layers").
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import asdict
from typing import Any, ClassVar, NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lidar_nav_envs._validation import check_integer, check_number, coerce_config
from lidar_nav_envs.preprocessing import OccupancyImageConfig

__all__ = [
    "ARCHITECTURES",
    "BEAM_COUNT_MULTIPLE",
    "BEAM_MIN_STD",
    "IMAGE_SIZE_MULTIPLE",
    "POSTERIOR_MIN_STD",
    "VAE",
    "ConvTranspose2dSummedBiasGrad",
    "ELBOParts",
    "ImageVAE",
    "RangeVAE",
    "VAEOutput",
    "build_model",
    "fill_invalid_ranges_torch",
    "gaussian_kl",
    "negative_elbo",
    "reparameterize",
    "soft_occupancy",
]

POSTERIOR_MIN_STD = 1e-4
"""Added to ``softplus(.)`` of the encoder's std outputs: the posterior std is at least this."""

BEAM_MIN_STD = 1e-3
"""Added to ``softplus(.)`` of :class:`RangeVAE`'s per-beam std (normalised range units)."""

IMAGE_SIZE_MULTIPLE = 64
""":class:`ImageVAE` halves the image six times: its side must be a multiple of 64."""

BEAM_COUNT_MULTIPLE = 72
""":class:`RangeVAE` downsamples the scan by 3 * 2 * 2 * 2 * 3; other beam counts are padded."""

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


class VAEOutput(NamedTuple):
    """What a VAE's ``forward`` returns (``N`` inputs, ``k`` latent dimensions).

    Attributes:
        recon: the decoder's distribution parameters for ``z``: ``(logits,)`` for
            :class:`ImageVAE` (Bernoulli logits, ``(N, 1, H, W)``), ``(beam_mean, beam_std)``
            for :class:`RangeVAE` (Gaussian per beam over the normalised range, each
            ``(N, num_beams)``). float32.
        target: what the reconstruction likelihood is evaluated on: the input image as float
            ``(N, 1, H, W)``, or the normalised, filled ranges ``(N, num_beams)`` in ``[0, 1]``.
        mean: posterior mean, float32 ``(N, k)``.
        std: posterior standard deviation, float32 ``(N, k)``, ``> 0``.
        z: the one reparameterised sample ``mean + std * eps`` that was decoded, ``(N, k)``.
    """

    recon: tuple[Tensor, ...]
    target: Tensor
    mean: Tensor
    std: Tensor
    z: Tensor


class ELBOParts(NamedTuple):
    """The two terms of :func:`negative_elbo`, each a detached float32 0-d tensor.

    Attributes:
        reconstruction: batch mean of ``-log p(x|z)`` (nats per input, summed over pixels or
            beams).
        kl: batch mean of ``KL(q(z|x) || N(0, I))`` (nats per input, summed over latent dims).
    """

    reconstruction: Tensor
    kl: Tensor


def gaussian_kl(mean: Tensor, std: Tensor) -> Tensor:
    """``KL(N(mean, diag(std^2)) || N(0, I))`` in closed form, summed over the last dim.

    ``0.5 * (mean^2 + std^2 - 1) - log(std)`` per dimension. Shapes ``(N, k) -> (N,)``.
    """
    return (0.5 * (mean.square() + std.square() - 1.0) - std.log()).sum(dim=-1)


def reparameterize(mean: Tensor, std: Tensor, generator: torch.Generator | None = None) -> Tensor:
    """One sample ``mean + std * eps``, ``eps ~ N(0, I)``; differentiable in ``mean`` and ``std``.

    ``eps`` is drawn on ``generator``'s device (so a CPU generator works for a GPU model and a
    seed gives the same noise on any device) and moved to ``mean``'s; without a generator, from
    the global RNG of ``mean``'s device. Same shape as ``mean``.
    """
    device = mean.device if generator is None else generator.device
    eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=device)
    return mean + std * eps.to(mean.device)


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
    before = torch.where(valid, index, -1).cummax(dim=-1).values
    after = torch.where(valid, index, beams).flip(-1).cummin(dim=-1).values.flip(-1)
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


class VAE(nn.Module):
    """Shared machinery of :class:`ImageVAE` and :class:`RangeVAE` (not used on its own).

    A subclass sets ``architecture`` and ``input_kind``, builds ``self.encoder`` (input ->
    ``2k`` posterior parameters) and ``self.decoder`` (``z`` -> raw decoder output), and
    implements :meth:`prepare`, :meth:`decoder_params`, :meth:`reconstruction_log_likelihood`
    and :meth:`config`.
    """

    architecture: ClassVar[str]
    input_kind: ClassVar[str]
    latent_dim: int
    encoder: nn.Sequential
    decoder: nn.Sequential

    def _float_dtype(self) -> torch.dtype:
        return next(self.parameters()).dtype

    def prepare(self, x: Tensor) -> Tensor:
        """Check ``x`` and turn it into the likelihood's target (see :attr:`VAEOutput.target`)."""
        raise NotImplementedError

    def encoder_input(self, target: Tensor) -> Tensor:
        """The encoder network's input for a prepared ``target`` (default: the target)."""
        return target

    def decoder_params(self, z: Tensor) -> tuple[Tensor, ...]:
        """The decoder's distribution parameters for latents ``z`` (``(N, k)``), float32."""
        raise NotImplementedError

    def reconstruction_log_likelihood(
        self, recon: tuple[Tensor, ...], target: Tensor, weights: Tensor | None = None
    ) -> Tensor:
        """``log p(target | z)`` per input, summed over pixels or beams: shape ``(N,)``.

        ``weights``, of the target's shape, multiplies each pixel's or beam's term (``None``:
        the plain likelihood).
        """
        raise NotImplementedError

    def config(self) -> dict[str, Any]:
        """JSON-able constructor params: ``build_model(m.architecture, **m.config())`` rebuilds."""
        raise NotImplementedError

    def posterior(self, target: Tensor) -> tuple[Tensor, Tensor]:
        """``(mean, std)`` of ``q(z|x)`` for a prepared target, each float32 ``(N, k)``."""
        head = self.encoder(self.encoder_input(target)).float()
        mean, raw_std = head.split(self.latent_dim, dim=1)
        return mean, F.softplus(raw_std) + POSTERIOR_MIN_STD

    def encode(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """The posterior's ``(mean, std)``, each float32 ``(N, latent_dim)``, ``std > 0``."""
        return self.posterior(self.prepare(x))

    def forward(self, x: Tensor, generator: torch.Generator | None = None) -> VAEOutput:
        """Encode, draw one latent sample (``eps`` from ``generator``) and decode it."""
        target = self.prepare(x)
        mean, std = self.posterior(target)
        z = reparameterize(mean, std, generator)
        return VAEOutput(self.decoder_params(z), target, mean, std, z)

    def extra_repr(self) -> str:
        return ", ".join(f"{key}={value!r}" for key, value in self.config().items())


class ImageVAE(VAE):
    """The paper's VAE over the binary local occupancy image (Table "Network architecture").

    Every convolution the table marks with *BN* has a batch normalisation on its INPUT (the
    paper: "a preceding batch normalization layer"); all five encoder convolutions are marked.
    Convolutions use ``padding=1`` ('same'-style), transposed convolutions ``padding=1,
    output_padding=1`` (exactly doubling). Shapes for the paper's ``320 x 320`` image, ``k =
    latent_dim`` (C x H x W):

    ========================================================  =============
    Encoder layer                                             output
    ========================================================  =============
    input: local image, float in {0, 1}                       1 x 320 x 320
    BatchNorm2d(1), Conv2d(1->32, 3x3, stride 2)              32 x 160 x 160
    MaxPool2d(2), ReLU                                        32 x 80 x 80
    BatchNorm2d(32), Conv2d(32->32, 3x3, stride 2), ReLU      32 x 40 x 40
    BatchNorm2d(32), Conv2d(32->64, 3x3, stride 1), ReLU      64 x 40 x 40
    AvgPool2d(2)                                              64 x 20 x 20
    BatchNorm2d(64), Conv2d(64->128, 3x3, stride 2), ReLU     128 x 10 x 10
    BatchNorm2d(128), Conv2d(128->128, 3x3, stride 2), ReLU   128 x 5 x 5
    Flatten                                                   3200
    Linear(3200->256), ReLU                                   256
    Linear(256->2k): mean, softplus(.) + 1e-4 = std           2k
    ========================================================  =============

    ========================================================  =============
    Decoder layer                                             output
    ========================================================  =============
    input: latent sample z                                    k
    Linear(k->256), ReLU                                      256
    Linear(256->3200), ReLU, reshape                          128 x 5 x 5
    ConvTranspose2d(128->128, 3x3, stride 2), ReLU            128 x 10 x 10
    ConvTranspose2d(128->64, 3x3, stride 2), ReLU             64 x 20 x 20
    ConvTranspose2d(64->64, 3x3, stride 2), ReLU              64 x 40 x 40
    ConvTranspose2d(64->32, 3x3, stride 2), ReLU              32 x 80 x 80
    ConvTranspose2d(32->32, 3x3, stride 2), ReLU              32 x 160 x 160
    ConvTranspose2d(32->32, 3x3, stride 2), ReLU              32 x 320 x 320
    Conv2d(32->1, 3x3, stride 1): Bernoulli logits            1 x 320 x 320
    ========================================================  =============

    The transposed convolutions are :class:`ConvTranspose2dSummedBiasGrad` (the stock layer's
    function, parameters and gradients; the bias gradient computed as a sum, for speed).
    The paper's first block is conv, ReLU, max pooling; here the ReLU follows the pooling. The
    two commute (``max`` is monotone, so ``relu(max(a, b)) = max(relu(a), relu(b))``, with the
    same gradients), and pooling first sends a quarter of the data through the ReLU (15-25 %
    faster encoding). The parameterless layers swap places; the state-dict keys are the same.

    Parameters for ``k = 16``: encoder 1,077,698 (convolutions 249,504, batch norms 514, dense
    819,456 + 8,224), decoder 1,122,305 (dense 4,352 + 822,400, convolutions 295,553), total
    2,200,003. With the batch norms
    placed AFTER each convolution instead (on 32, 32, 64, 128, 128 channels: 768 parameters
    instead of 1 + 32 + 32 + 64 + 128 channels: 514) the encoder has 1,077,952 and the total is
    2,200,257, the figure in ``FACTS.md``. Batch-norm running statistics are buffers, not
    parameters.

    Other image sizes: any multiple of 64 runs the same layers (the spatial size after the
    encoder is ``size / 64``; the dense layers next to it grow or shrink with it); the paper
    only used 320.

    Args:
        latent_dim: ``k``, the latent size (the paper leaves it open; 16 here by default).
        image_config: the occupancy image the model takes (an
            :class:`~lidar_nav_envs.preprocessing.OccupancyImageConfig` or a mapping of its
            fields); only ``size`` shapes the network, ``extent`` and ``max_range`` tell
            :class:`~lidar_nav_envs.wrappers.LatentObservation` how to draw the image.

    Raises:
        ValueError: ``image_config.size`` is not a positive multiple of 64, or ``latent_dim``
            is not positive.
    """

    architecture: ClassVar[str] = "image-vae"
    input_kind: ClassVar[str] = "image"

    def __init__(
        self,
        latent_dim: int = 16,
        image_config: OccupancyImageConfig | Mapping[str, Any] = OccupancyImageConfig(),  # noqa: B008 - frozen
    ) -> None:
        super().__init__()
        name = type(self).__name__
        check_integer(name, "latent_dim", latent_dim, low=1, high=65536)
        config = coerce_config(OccupancyImageConfig, image_config, f"{name}.image_config")
        if config.size % IMAGE_SIZE_MULTIPLE:
            raise ValueError(
                f"{name}: image_config.size must be a multiple of {IMAGE_SIZE_MULTIPLE} (the "
                f"encoder halves it six times; the paper uses 320), got {config.size}"
            )
        self.latent_dim = int(latent_dim)
        self.image_config = config
        cells = config.size // IMAGE_SIZE_MULTIPLE  # 5 for 320
        flat = 128 * cells * cells

        def conv(c_in: int, c_out: int, stride: int) -> list[nn.Module]:
            return [
                nn.BatchNorm2d(c_in),
                nn.Conv2d(c_in, c_out, 3, stride=stride, padding=1),
                nn.ReLU(),
            ]

        def up(c_in: int, c_out: int) -> list[nn.Module]:
            return [
                ConvTranspose2dSummedBiasGrad(
                    c_in, c_out, 3, stride=2, padding=1, output_padding=1
                ),
                nn.ReLU(),
            ]

        first = conv(1, 32, 2)
        self.encoder = nn.Sequential(
            *first[:2],
            nn.MaxPool2d(2),
            first[2],  # ReLU after the pooling: see the class docstring
            *conv(32, 32, 2),
            *conv(32, 64, 1),
            nn.AvgPool2d(2),
            *conv(64, 128, 2),
            *conv(128, 128, 2),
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
            nn.Unflatten(1, (128, cells, cells)),
            *up(128, 128),
            *up(128, 64),
            *up(64, 64),
            *up(64, 32),
            *up(32, 32),
            *up(32, 32),
            nn.Conv2d(32, 1, 3, stride=1, padding=1),
        )

    def set_output_base_rate(self, probability: float) -> None:
        """Set the last layer's bias to ``logit(probability)``: before training, every pixel's
        occupancy probability is then about ``probability`` (e.g. the training images' mean
        occupancy, ~0.004 in the simple room) instead of about 0.5, so the first steps are not
        spent on emptying the image. Weights are left as they are."""
        if not 0.0 < probability < 1.0:
            raise ValueError(f"probability must be in (0, 1), got {probability!r}")
        output = self.decoder[-1]
        with torch.no_grad():
            output.bias.fill_(math.log(probability / (1.0 - probability)))

    def prepare(self, x: Tensor) -> Tensor:
        """``x``: ``(N, 1, size, size)`` images, 1 = occupied (bool or float), any memory format.

        Returns ``x`` as the model's float dtype (memory format kept).
        """
        size = self.image_config.size
        if x.ndim != 4 or tuple(x.shape[1:]) != (1, size, size):
            raise ValueError(
                f"{type(self).__name__} takes images of shape (N, 1, {size}, {size}), got "
                f"{tuple(x.shape)}"
            )
        return x.to(self._float_dtype())

    def decode(self, z: Tensor) -> Tensor:
        """Bernoulli logits ``(N, 1, size, size)`` of every pixel being occupied, for ``z (N, k)``.

        The dtype is autocast's (bfloat16 under CPU autocast); :meth:`decoder_params` gives float32.
        """
        return self.decoder(z)

    def decoder_params(self, z: Tensor) -> tuple[Tensor, ...]:
        return (self.decode(z).float(),)

    def reconstruction_probabilities(self, z: Tensor) -> Tensor:
        """Per-pixel occupancy probabilities ``sigmoid(logits)``: float32 ``(N, 1, size, size)``.

        The decoder's expectation, which the paper's MSE metric uses.
        """
        return torch.sigmoid(self.decode(z).float())

    def reconstruction_log_likelihood(
        self, recon: tuple[Tensor, ...], target: Tensor, weights: Tensor | None = None
    ) -> Tensor:
        """Bernoulli ``log p(image | z)`` summed over the pixels of each image: ``(N,)`` nats.

        ``weights`` (the target's shape) multiplies each pixel's term before the sum.
        """
        (logits,) = recon
        bce = F.binary_cross_entropy_with_logits(logits.float(), target.float(), reduction="none")
        if weights is not None:
            bce = bce * weights.float()
        return -bce.sum(dim=(1, 2, 3))

    def config(self) -> dict[str, Any]:
        return {"latent_dim": self.latent_dim, "image_config": asdict(self.image_config)}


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


def soft_occupancy(images: Tensor, sigma_px: float) -> Tensor:
    """A distance-based soft target: ``exp(-d^2 / (2 sigma^2))`` per pixel, ``d`` the distance
    in pixels to the nearest occupied pixel of the same image (1 on occupied pixels; offsets
    of more than ``ceil(3 sigma)`` pixels along a row or column count as 0); ``sigma_px = 0``
    gives ``images`` back as float32.

    ``images``: ``(N, 1, H, W)``, 1 = occupied (bool or float in [0, 1]); returns float32 of
    the same shape and memory format. The Gaussian of the distance separates into a row and a
    column factor, so the max over neighbours is two 1D passes of ``2 * ceil(3 sigma) + 1``
    shifts each (exact for the Euclidean distance).
    """
    check_number("soft_occupancy", "sigma_px", sigma_px, low=0.0, high=64.0)
    out = images.float()
    if sigma_px == 0.0:
        return out
    radius = math.ceil(3.0 * sigma_px)
    factors = [math.exp(-(d * d) / (2.0 * sigma_px * sigma_px)) for d in range(radius + 1)]
    for dim in (2, 3):
        padded = F.pad(out, (radius, radius, 0, 0) if dim == 3 else (0, 0, radius, radius))
        size = out.shape[dim]
        result = out.clone()
        for d in range(1, radius + 1):
            for start in (radius - d, radius + d):
                torch.maximum(result, padded.narrow(dim, start, size) * factors[d], out=result)
        out = result
    return out


def negative_elbo(
    model: VAE,
    x: Tensor,
    beta: float = 1.0,
    *,
    generator: torch.Generator | None = None,
    weights: Tensor | None = None,
    target: Tensor | None = None,
) -> tuple[Tensor, ELBOParts]:
    """The paper's Eq. 1 negated: ``-E_q[log p(x|z)] + beta * KL(q(z|x) || N(0, I))``.

    One reparameterised latent sample per input (``eps`` from ``generator`` if given); the
    reconstruction term is the model's log-likelihood summed over pixels (Bernoulli, via
    ``binary_cross_entropy_with_logits``) or beams (Gaussian over normalised ranges), the KL in
    closed form summed over latent dims; both averaged over the batch. Computed in float32
    with autocast off, whatever the model ran in.

    Args:
        model: an :class:`ImageVAE` or :class:`RangeVAE` (train or eval mode as you set it).
        x: a batch the model's ``encode`` takes.
        beta: the KL weight (Higgins et al.; 1 = the plain VAE; the paper tried up to 5).
        weights: ``None`` for the paper's ELBO, else factors on the per-pixel or per-beam
            log-likelihood terms, of the target's shape (``(N, 1, H, W)`` images, ``(N,
            num_beams)`` scans): a *weighted* likelihood, e.g. one that lets small obstacles
            count (:mod:`lidar_nav_envs.scan_segments`). The reconstruction part is then the
            weighted sum.
        target: ``None`` for the paper's ELBO (the likelihood of ``x`` itself), else the
            likelihood's target in the prepared input's shape, e.g. the image VAE's
            :func:`soft_occupancy` of ``x`` (the encoder still sees ``x``).

    Returns:
        ``(loss, parts)``: the 0-d loss to minimise (nats per input) and the detached
        :class:`ELBOParts`.
    """
    check_number("negative_elbo", "beta", beta, low=0.0, high=1e6)
    output = model(x, generator=generator)
    with torch.autocast(device_type=output.mean.device.type, enabled=False):
        reconstruction = -model.reconstruction_log_likelihood(
            output.recon, output.target if target is None else target, weights
        ).mean()
        kl = gaussian_kl(output.mean.float(), output.std.float()).mean()
        loss = reconstruction + beta * kl
    return loss, ELBOParts(reconstruction.detach(), kl.detach())


ARCHITECTURES: dict[str, type[VAE]] = {
    ImageVAE.architecture: ImageVAE,
    RangeVAE.architecture: RangeVAE,
}
"""Architecture name (as in a model's JSON sidecar) -> class."""


def build_model(architecture: str, **params: Any) -> VAE:
    """A fresh model from its architecture name and constructor params (a sidecar's fields).

    ``build_model(model.architecture, **model.config())`` rebuilds ``model``'s architecture
    (the weights are loaded separately).

    Raises:
        ValueError: unknown ``architecture`` (the known names are listed).
        TypeError: a param the architecture does not take (the known ones are listed), or one
            of the wrong type.
    """
    cls = ARCHITECTURES.get(architecture) if isinstance(architecture, str) else None
    if cls is None:
        raise ValueError(f"unknown architecture {architecture!r}; known: {sorted(ARCHITECTURES)}")
    known = list(inspect.signature(cls).parameters)
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise TypeError(f"{architecture}: unknown param(s) {unknown}; known params: {known}")
    return cls(**params)
