"""The shared machinery of the paper's variational autoencoders: the posterior and ``forward``.

Both VAEs (:class:`~lidar_nav_envs.models.image_vae.ImageVAE`, the occupancy-image VAE, and
:class:`~lidar_nav_envs.models.range_vae.RangeVAE`, the range VAE baseline) encode into a
diagonal Gaussian posterior ``q(z|x) = N(mean, diag(std^2))`` over a ``latent_dim = k``
dimensional latent with a standard normal prior, and follow the encoder protocol of
:mod:`lidar_nav_envs.encoders` (``input_kind``, ``latent_dim``, ``encode(x) -> (mean, std)``), so
:class:`~lidar_nav_envs.wrappers.LatentObservation` takes them directly.

Posterior parametrisation: the encoder's last dense layer has ``2k`` outputs; the first ``k``
are the mean, the next ``k`` pass through ``softplus`` and get :data:`POSTERIOR_MIN_STD`
(``1e-4``) added, so ``std > 0`` always and ``log(std)`` in the KL term stays finite.

Mixed precision: both models run under ``torch.autocast(device_type, dtype=torch.bfloat16)``.
The posterior's mean and std, the decoder's distribution parameters and every loss term are
computed in float32 whatever the autocast state.
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["POSTERIOR_MIN_STD", "VAE", "VAEOutput", "reparameterize"]

POSTERIOR_MIN_STD = 1e-4
"""Added to ``softplus(.)`` of the encoder's std outputs: the posterior std is at least this."""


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


def reparameterize(mean: Tensor, std: Tensor, generator: torch.Generator | None = None) -> Tensor:
    """One sample ``mean + std * eps``, ``eps ~ N(0, I)``; differentiable in ``mean`` and ``std``.

    ``eps`` is drawn on ``generator``'s device (so a CPU generator works for a GPU model and a
    seed gives the same noise on any device) and moved to ``mean``'s; without a generator, from
    the global RNG of ``mean``'s device. Same shape as ``mean``.
    """
    device = mean.device if generator is None else generator.device
    eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=device)
    return mean + std * eps.to(mean.device)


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
