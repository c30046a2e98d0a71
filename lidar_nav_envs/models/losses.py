"""The VAEs' training loss: the negative ELBO, its KL term and the soft occupancy target.

Training minimises :func:`negative_elbo`, the paper's Eq. 1 negated (with Higgins et al.'s
``beta``), computed in float32 whatever the autocast state.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor

from lidar_nav_envs._validation import check_number
from lidar_nav_envs.models.image_vae import ImageVAE
from lidar_nav_envs.models.vae import VAE

__all__ = ["ELBOParts", "gaussian_kl", "negative_elbo", "soft_occupancy"]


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
    focal_gamma: float = 0.0,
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
        focal_gamma: image VAE only: the focal factor ``(1 - p_t)^gamma`` on each pixel's
            term (:meth:`ImageVAE.reconstruction_log_likelihood`); 0 = the paper's ELBO.

    Returns:
        ``(loss, parts)``: the 0-d loss to minimise (nats per input) and the detached
        :class:`ELBOParts`.
    """
    check_number("negative_elbo", "beta", beta, low=0.0, high=1e6)
    check_number("negative_elbo", "focal_gamma", focal_gamma, low=0.0, high=10.0)
    if focal_gamma and not isinstance(model, ImageVAE):
        raise ValueError(
            f"negative_elbo: focal_gamma is for the image VAE's Bernoulli pixels, not a "
            f"{type(model).__name__}"
        )
    focal = {"focal_gamma": focal_gamma} if focal_gamma else {}
    output = model(x, generator=generator)
    with torch.autocast(device_type=output.mean.device.type, enabled=False):
        reconstruction = -model.reconstruction_log_likelihood(
            output.recon, output.target if target is None else target, weights, **focal
        ).mean()
        kl = gaussian_kl(output.mean.float(), output.std.float()).mean()
        loss = reconstruction + beta * kl
    return loss, ELBOParts(reconstruction.detach(), kl.detach())
