"""The paper's image VAE: a 2D CNN over the binary local occupancy image.

:class:`ImageVAE` is the paper's Table "Network architecture": a 2D CNN over the binary
``320 x 320`` local occupancy image, an independent Bernoulli per pixel as the decoder.

Mixed precision and memory format: it runs under
``torch.autocast(device_type, dtype=torch.bfloat16)`` and with
``model.to(memory_format=torch.channels_last)`` and a channels-last input. Its transposed
convolutions compute their bias gradient as a plain sum
(:class:`~lidar_nav_envs.models.layers.ConvTranspose2dSummedBiasGrad`) and its first ReLU
follows the max pooling: the same function, parameters and gradients as the paper's layers,
faster on the CPU (``speed/vae_training_speed.py``, "lean layers").
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict
from typing import Any, ClassVar

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lidar_nav_envs._validation import check_integer, coerce_config
from lidar_nav_envs.models.layers import ConvTranspose2dSummedBiasGrad, CoordinateChannels
from lidar_nav_envs.models.vae import VAE
from lidar_nav_envs.preprocessing import OccupancyImageConfig

__all__ = ["IMAGE_SIZE_MULTIPLE", "ImageVAE"]

IMAGE_SIZE_MULTIPLE = 64
""":class:`ImageVAE` halves the image six times: its side must be a multiple of 64."""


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
    2,200,257 (the count usually quoted for this layout). Batch-norm running statistics are
    buffers, not parameters.

    Coordinate channels (``coordinate_channels=True``, a deviation from the paper): each
    encoder convolution (after its batch normalisation) and each decoder convolution below the
    full image size (the inputs of 5 to 80 pixels) also sees every pixel's column and row in
    ``[-1, 1]`` as two more input channels
    (:class:`~lidar_nav_envs.models.layers.CoordinateChannels`): 2 x 9 x ``c_out`` more weights
    per convolution, 12,672 in all (encoder 6,912, decoder 5,760). Translation-equivariant
    convolutions learn slowly to map a coordinate to a pixel (Liu et al., 2018), and the decoder
    must draw a pole of about 5 pixels where the latent says it is; the two full-size layers
    (160 -> 320 and the output) only draw locally and are the costliest to widen. Off (the
    default): the paper's layers, state-dict keys and parameter counts.

    Other image sizes: any multiple of 64 runs the same layers (the spatial size after the
    encoder is ``size / 64``; the dense layers next to it grow or shrink with it); the paper
    only used 320.

    Args:
        latent_dim: ``k``, the latent size (the paper leaves it open; 16 here by default).
        image_config: the occupancy image the model takes (an
            :class:`~lidar_nav_envs.preprocessing.OccupancyImageConfig` or a mapping of its
            fields); only ``size`` shapes the network, ``extent`` and ``max_range`` tell
            :class:`~lidar_nav_envs.wrappers.LatentObservation` how to draw the image.
        coordinate_channels: give every convolution the pixels' positions as two more input
            channels (see above); ``False``: the paper's architecture.

    Raises:
        ValueError: ``image_config.size`` is not a positive multiple of 64, ``latent_dim``
            is not positive, or ``coordinate_channels`` is not a bool.
    """

    architecture: ClassVar[str] = "image-vae"
    input_kind: ClassVar[str] = "image"

    def __init__(
        self,
        latent_dim: int = 16,
        image_config: OccupancyImageConfig | Mapping[str, Any] = OccupancyImageConfig(),  # noqa: B008 - frozen
        coordinate_channels: bool = False,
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
        if not isinstance(coordinate_channels, bool):
            raise ValueError(
                f"{name}: coordinate_channels must be a bool, got {coordinate_channels!r}"
            )
        self.latent_dim = int(latent_dim)
        self.image_config = config
        self.coordinate_channels = coordinate_channels
        cells = config.size // IMAGE_SIZE_MULTIPLE  # 5 for 320
        flat = 128 * cells * cells
        extra = 2 if coordinate_channels else 0

        def positions() -> list[nn.Module]:
            return [CoordinateChannels()] if coordinate_channels else []

        def conv(c_in: int, c_out: int, stride: int) -> list[nn.Module]:
            return [
                nn.BatchNorm2d(c_in),
                *positions(),
                nn.Conv2d(c_in + extra, c_out, 3, stride=stride, padding=1),
                nn.ReLU(),
            ]

        def up(c_in: int, c_out: int, located: bool = True) -> list[nn.Module]:
            more = extra if located else 0
            return [
                *(positions() if located else []),
                ConvTranspose2dSummedBiasGrad(
                    c_in + more, c_out, 3, stride=2, padding=1, output_padding=1
                ),
                nn.ReLU(),
            ]

        first = conv(1, 32, 2)
        self.encoder = nn.Sequential(
            *first[:-1],
            nn.MaxPool2d(2),
            first[-1],  # ReLU after the pooling: see the class docstring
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
            *up(32, 32, located=False),  # the two full-size layers draw locally: see above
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
        self,
        recon: tuple[Tensor, ...],
        target: Tensor,
        weights: Tensor | None = None,
        *,
        focal_gamma: float = 0.0,
    ) -> Tensor:
        """Bernoulli ``log p(image | z)`` summed over the pixels of each image: ``(N,)`` nats.

        ``weights`` (the target's shape) multiplies each pixel's term before the sum. With
        ``focal_gamma > 0`` each pixel's term is also multiplied by ``(1 - p_t)^gamma`` (Lin et
        al.'s focal loss; ``p_t = y p + (1 - y)(1 - p)``, the probability given to the target
        ``y``): pixels the decoder already draws well count less, so a few hard pixels (a pole)
        are not outweighed by thousands of easy ones. 0: the plain likelihood.
        """
        (logits,) = recon
        logits, target = logits.float(), target.float()
        bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
        if focal_gamma:
            p = torch.sigmoid(logits)
            p_target = target * p + (1.0 - target) * (1.0 - p)
            bce = bce * (1.0 - p_target).clamp_min(0.0).pow(focal_gamma)
        if weights is not None:
            bce = bce * weights.float()
        return -bce.sum(dim=(1, 2, 3))

    def config(self) -> dict[str, Any]:
        config: dict[str, Any] = {
            "latent_dim": self.latent_dim,
            "image_config": asdict(self.image_config),
        }
        if self.coordinate_channels:  # the paper's layout keeps its bundled sidecars' params
            config["coordinate_channels"] = True
        return config
