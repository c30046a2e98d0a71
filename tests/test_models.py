"""The VAEs: the paper's layers and parameter counts, the loss, training, the encoder protocol.

Expected shapes and parameter counts are written out from the paper's Table "Network
architecture" (image VAE) and from RangeVAE's documented layers, not taken from the code. Small
batches and a 64-pixel image wherever the paper's 320 pixels are not the point, so each test
runs in well under a second or two on two CPU cores.
"""

from __future__ import annotations

import itertools
import json
import math
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from gymnasium import spaces  # noqa: E402
from lidar_nav_envs.wrappers import LatentObservation  # noqa: E402

from lidar_nav_envs.encoders import resolve_encoder  # noqa: E402
from lidar_nav_envs.models import (  # noqa: E402
    ELBOParts,
    ImageVAE,
    RangeVAE,
    TorchEncoder,
    VAEOutput,
    build_model,
    negative_elbo,
)
from lidar_nav_envs.models.layers import (  # noqa: E402
    ConvTranspose2dSummedBiasGrad,
    CoordinateChannels,
)
from lidar_nav_envs.models.losses import gaussian_kl, soft_occupancy  # noqa: E402
from lidar_nav_envs.models.range_vae import fill_invalid_ranges_torch  # noqa: E402
from lidar_nav_envs.preprocessing import (  # noqa: E402
    OccupancyImageConfig,
    fill_invalid_ranges,
    occupancy_images,
)
from lidar_nav_envs.sensor import LidarConfig  # noqa: E402

K = 16
SMALL_IMAGE = OccupancyImageConfig(size=64)


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """One intra-op thread for these small tensors, restored afterwards.

    A second thread gains little here, and on a shared 2-core machine it stalls in OpenMP
    spin-waits whenever the other core is busy (measured: ~2 s instead of 0.03 s per step).
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def noiseless(num_beams: int, fov_deg: float = 360.0) -> LidarConfig:
    return LidarConfig(
        num_beams=num_beams, fov_deg=fov_deg, range_noise_std=0.0, dropout_probability=0.0
    )


def room_scans(num: int, lidar: LidarConfig, seed: int = 0) -> np.ndarray:
    """Exact ranges inside random axis-aligned rooms, 10 m max range, 3 % of beams invalid."""
    rng = np.random.default_rng(seed)
    scans = np.empty((num, lidar.num_beams), dtype=np.float32)
    for i in range(num):
        width, height = rng.uniform(3.0, 14.0, 2)
        x, y = rng.uniform(0.5, 1.0, 2) * (width - 1.0, height - 1.0)
        angles = lidar.beam_angles + rng.uniform(-math.pi, math.pi)
        c, s = np.cos(angles), np.sin(angles)
        with np.errstate(divide="ignore"):
            tx = np.where(c > 0, (width - x) / c, np.where(c < 0, -x / c, np.inf))
            ty = np.where(s > 0, (height - y) / s, np.where(s < 0, -y / s, np.inf))
        ranges = np.minimum(tx, ty)
        ranges[(ranges > lidar.max_range) | (rng.random(lidar.num_beams) < 0.03)] = 0.0
        scans[i] = ranges
    return scans


def layer_shapes(sequential: torch.nn.Sequential, x: torch.Tensor) -> list[tuple[str, tuple]]:
    """(layer type, output shape without the batch dim) for every layer, walking the Sequential."""
    shapes = []
    for layer in sequential:
        x = layer(x)
        shapes.append((type(layer).__name__, tuple(x.shape[1:])))
    return shapes


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def conv_params(c_in: int, c_out: int, kernel: int) -> int:
    """A convolution (any dimension, square ``kernel``-sized) with bias."""
    return c_in * c_out * kernel + c_out


def dense(n_in: int, n_out: int) -> int:
    return n_in * n_out + n_out


def batch_norm(channels: int) -> int:
    return 2 * channels  # weight and bias; running statistics are buffers


# ----------------------------------------------------------------------------- image VAE


def test_image_vae_layer_shapes_follow_the_paper():
    torch.manual_seed(0)
    model = ImageVAE(latent_dim=K)
    with torch.no_grad():
        encoder = layer_shapes(model.encoder, torch.zeros(2, 1, 320, 320))
        decoder = layer_shapes(model.decoder, torch.zeros(2, K))
    block = ["BatchNorm2d", "Conv2d", "ReLU"]
    assert [name for name, _ in encoder] == [
        "BatchNorm2d", "Conv2d", "MaxPool2d", "ReLU", *block, *block, "AvgPool2d", *block, *block,
        "Flatten", "Linear", "ReLU", "Linear",
    ]  # fmt: skip
    assert [shape for _, shape in encoder] == [
        (1, 320, 320), (32, 160, 160),  # BN(1) precedes the first conv
        (32, 80, 80), (32, 80, 80),  # pooling, then the ReLU (they commute)
        (32, 80, 80), (32, 40, 40), (32, 40, 40),
        (32, 40, 40), (64, 40, 40), (64, 40, 40),
        (64, 20, 20),
        (64, 20, 20), (128, 10, 10), (128, 10, 10),
        (128, 10, 10), (128, 5, 5), (128, 5, 5),
        (3200,), (256,), (256,), (2 * K,),
    ]  # fmt: skip
    assert [name for name, _ in decoder] == [
        "Linear", "ReLU", "Linear", "ReLU", "Unflatten",
        *["ConvTranspose2dSummedBiasGrad", "ReLU"] * 6,
        "Conv2d",
    ]  # fmt: skip
    assert [shape for name, shape in decoder if name != "ReLU"] == [
        (256,), (3200,), (128, 5, 5),
        (128, 10, 10), (64, 20, 20), (64, 40, 40), (32, 80, 80), (32, 160, 160), (32, 320, 320),
        (1, 320, 320),
    ]  # fmt: skip
    # Batch norms sit on each conv's input: their channel count is the conv's in_channels.
    layers = list(model.encoder)
    for bn, conv in itertools.pairwise(layers):
        if isinstance(conv, torch.nn.Conv2d):
            assert isinstance(bn, torch.nn.BatchNorm2d) and bn.num_features == conv.in_channels


def test_image_vae_parameter_count_by_hand():
    model = ImageVAE(latent_dim=K)
    convs = (
        conv_params(1, 32, 9)
        + conv_params(32, 32, 9)
        + conv_params(32, 64, 9)
        + conv_params(64, 128, 9)
        + conv_params(128, 128, 9)
    )  # 320 + 9,248 + 18,496 + 73,856 + 147,584 = 249,504
    norms = batch_norm(1) + batch_norm(32) + batch_norm(32) + batch_norm(64) + batch_norm(128)
    encoder = convs + norms + dense(5 * 5 * 128, 256) + dense(256, 2 * K)
    decoder = (
        dense(K, 256)
        + dense(256, 5 * 5 * 128)
        + conv_params(128, 128, 9)
        + conv_params(128, 64, 9)
        + conv_params(64, 64, 9)
        + conv_params(64, 32, 9)
        + conv_params(32, 32, 9)
        + conv_params(32, 32, 9)
        + conv_params(32, 1, 9)
    )
    assert (convs, norms, encoder, decoder) == (249_504, 514, 1_077_698, 1_122_305)
    assert n_params(model.encoder) == encoder
    assert n_params(model.decoder) == decoder
    assert n_params(model) == 2_200_003
    # 2,200,257 (the usual count) has the norms after each conv (32, 32, 64, 128, 128 channels).
    after = batch_norm(32) + batch_norm(32) + batch_norm(64) + batch_norm(128) + batch_norm(128)
    assert n_params(model) - norms + after == 2_200_257


def test_coordinate_channels_append_each_pixels_column_and_row():
    x = torch.randn(2, 3, 4, 5)
    out = CoordinateChannels()(x)
    assert out.shape == (2, 5, 4, 5)
    assert torch.equal(out[:, :3], x)
    columns = torch.tensor([-1.0, -0.5, 0.0, 0.5, 1.0])
    rows = torch.tensor([-1.0, -1.0 / 3.0, 1.0 / 3.0, 1.0])
    for n in range(2):
        torch.testing.assert_close(out[n, 3], columns.expand(4, 5))
        torch.testing.assert_close(out[n, 4], rows[:, None].expand(4, 5))
    last = CoordinateChannels()(x.to(memory_format=torch.channels_last))
    assert last.is_contiguous(memory_format=torch.channels_last) and torch.equal(last, out)
    with pytest.raises(ValueError, match="CoordinateChannels takes"):
        CoordinateChannels()(torch.zeros(2, 3, 4))


def test_image_vae_coordinate_channels_widen_the_located_convolutions_by_two_inputs():
    plain, located = ImageVAE(latent_dim=K), ImageVAE(latent_dim=K, coordinate_channels=True)
    encoder_outputs = (32, 32, 64, 128, 128)  # every encoder convolution sees the positions
    decoder_outputs = (128, 64, 64, 32, 32)  # all but the full-size layers (160 -> 320, last)
    extra_encoder = sum(2 * 9 * c_out for c_out in encoder_outputs)
    extra_decoder = sum(2 * 9 * c_out for c_out in decoder_outputs)
    assert (extra_encoder, extra_decoder) == (6_912, 5_760)
    assert n_params(located.encoder) == n_params(plain.encoder) + extra_encoder
    assert n_params(located.decoder) == n_params(plain.decoder) + extra_decoder
    assert sum(isinstance(m, CoordinateChannels) for m in located.modules()) == 10
    assert not any(isinstance(m, CoordinateChannels) for m in plain.modules())
    assert plain.config().keys() == {"latent_dim", "image_config"}  # bundled sidecars unchanged
    assert located.config()["coordinate_channels"] is True
    with torch.no_grad():
        out = located.eval()(torch.zeros(2, 1, 320, 320))
    assert out.recon[0].shape == (2, 1, 320, 320) and out.mean.shape == (2, K)
    with pytest.raises(ValueError, match="coordinate_channels must be a bool"):
        ImageVAE(coordinate_channels=1)


@pytest.mark.parametrize("size", [64, 128])
def test_image_vae_other_sizes_multiple_of_64(size):
    torch.manual_seed(0)
    model = ImageVAE(latent_dim=3, image_config=OccupancyImageConfig(size=size))
    out = model(torch.zeros(2, 1, size, size))
    assert out.recon[0].shape == (2, 1, size, size)
    assert out.mean.shape == out.std.shape == out.z.shape == (2, 3)


@pytest.mark.parametrize("size", [100, 320 + 32, 32])
def test_image_vae_rejects_sizes_its_layers_cannot_take(size):
    with pytest.raises(ValueError, match="multiple of 64"):
        ImageVAE(image_config=OccupancyImageConfig(size=size))


def test_image_vae_rejects_wrong_input_shape():
    model = ImageVAE(image_config=SMALL_IMAGE)
    with pytest.raises(ValueError, match=r"\(N, 1, 64, 64\)"):
        model.encode(torch.zeros(2, 64, 64))
    with pytest.raises(ValueError, match=r"\(N, 1, 64, 64\)"):
        model.encode(torch.zeros(2, 1, 320, 320))


# ----------------------------------------------------------------------------- range VAE


def test_range_vae_layer_shapes_as_documented():
    torch.manual_seed(0)
    model = RangeVAE(latent_dim=K)
    with torch.no_grad():
        encoder = layer_shapes(model.encoder, torch.rand(2, 1, 1080))
        decoder = layer_shapes(model.decoder, torch.zeros(2, K))
    assert encoder == [
        ("BatchNorm1d", (1, 1080)), ("Conv1d", (32, 360)), ("ReLU", (32, 360)),
        ("MaxPool1d", (32, 180)),
        ("BatchNorm1d", (32, 180)), ("Conv1d", (32, 90)), ("ReLU", (32, 90)),
        ("BatchNorm1d", (32, 90)), ("Conv1d", (64, 90)), ("ReLU", (64, 90)),
        ("AvgPool1d", (64, 45)),
        ("BatchNorm1d", (64, 45)), ("Conv1d", (128, 15)), ("ReLU", (128, 15)),
        ("BatchNorm1d", (128, 15)), ("Conv1d", (128, 15)), ("ReLU", (128, 15)),
        ("Flatten", (1920,)), ("Linear", (256,)), ("ReLU", (256,)), ("Linear", (2 * K,)),
    ]  # fmt: skip
    assert [shape for name, shape in decoder if name not in ("ReLU", "Upsample")] == [
        (256,), (1920,), (128, 15),
        (128, 45), (64, 90), (32, 180), (32, 360), (32, 1080),
        (2, 1080),
    ]  # fmt: skip
    upsampled = [shape[-1] for name, shape in decoder if name == "Upsample"]
    assert upsampled == [45, 90, 180, 360, 1080]
    convs = [m for m in model.modules() if isinstance(m, torch.nn.Conv1d)]
    encoder_convs = [(m.kernel_size[0], m.stride[0]) for m in model.encoder if m in convs]
    assert encoder_convs == [(7, 3), (5, 2), (3, 1), (3, 3), (3, 1)]
    assert len(convs) == 11 and all(m.padding_mode == "circular" for m in convs)


def test_range_vae_parameter_count_by_hand():
    model = RangeVAE(latent_dim=K, num_beams=1080)
    convs = (
        conv_params(1, 32, 7)
        + conv_params(32, 32, 5)
        + conv_params(32, 64, 3)
        + conv_params(64, 128, 3)
        + conv_params(128, 128, 3)
    )  # 256 + 5,152 + 6,208 + 24,704 + 49,280 = 85,600
    norms = batch_norm(1) + batch_norm(32) + batch_norm(32) + batch_norm(64) + batch_norm(128)
    encoder = convs + norms + dense(15 * 128, 256) + dense(256, 2 * K)
    decoder = (
        dense(K, 256)
        + dense(256, 15 * 128)
        + conv_params(128, 128, 3)
        + conv_params(128, 64, 3)
        + conv_params(64, 32, 5)
        + conv_params(32, 32, 3)
        + conv_params(32, 32, 7)
        + conv_params(32, 2, 3)
    )
    assert (encoder, decoder) == (586_114, 592_482)
    assert n_params(model.encoder) == encoder
    assert n_params(model.decoder) == decoder
    assert n_params(model) == 1_178_596


@pytest.mark.parametrize("num_beams", [72, 360, 1440])
def test_range_vae_other_beam_counts(num_beams):
    torch.manual_seed(0)
    model = RangeVAE(latent_dim=4, num_beams=num_beams)
    out = model(torch.rand(3, num_beams) * 10.0)
    assert [part.shape for part in out.recon] == [(3, num_beams)] * 2
    assert out.mean.shape == (3, 4)


@pytest.mark.parametrize(("num_beams", "full_circle"), [(180, False), (12, True), (1081, True)])
def test_range_vae_pads_other_beam_counts(num_beams, full_circle):
    """Counts that are no multiple of 72 are padded for the encoder and cropped after decoding."""
    torch.manual_seed(0)
    model = RangeVAE(latent_dim=4, num_beams=num_beams, full_circle=full_circle)
    scans = torch.rand(3, num_beams) * 10.0
    out = model(scans)
    assert [part.shape for part in out.recon] == [(3, num_beams)] * 2
    padded = model.encoder_input(model.prepare(scans))
    assert padded.shape[-1] % 72 == 0
    left = model._pad[0]
    torch.testing.assert_close(padded[:, 0, left : left + num_beams], model.prepare(scans))


def test_range_vae_rejects_wrong_input_shape():
    with pytest.raises(ValueError, match=r"\(N, 360\)"):
        RangeVAE(num_beams=360).encode(torch.rand(2, 1080))


@pytest.mark.parametrize("full_circle", [True, False])
def test_range_encoder_padding_wraps_only_for_a_full_circle(full_circle):
    # The first conv's output at beam 0 sees the last beams only through circular padding.
    torch.manual_seed(0)
    model = RangeVAE(num_beams=72, full_circle=full_circle).eval()
    x = torch.rand(1, 1, 72, requires_grad=True)
    model.encoder[:2](x)[0, :, 0].sum().backward()
    assert x.grad is not None
    wraps = bool(x.grad[0, 0, -3:].abs().sum() > 0)
    assert wraps == full_circle
    assert x.grad[0, 0, 4:-3].abs().sum() == 0  # kernel 7 around beam 0: beams -3..3 only


def test_range_vae_normalises_and_fills_before_encoding():
    model = RangeVAE(num_beams=72, max_range=8.0)
    ranges = torch.full((1, 72), 4.0)
    ranges[0, 10] = 0.0  # invalid: between two 4 m beams
    ranges[0, 20] = 9.0  # above max_range: invalid too
    ranges[0, 30] = 2.0
    target = model.prepare(ranges)
    expected = torch.full((1, 72), 0.5)
    expected[0, 30] = 0.25
    torch.testing.assert_close(target, expected)


def test_torch_fill_equals_numpy_fill_invalid_ranges():
    rng = np.random.default_rng(0)
    for fov in (360.0, 270.0):
        lidar = noiseless(144, fov)
        scans = rng.uniform(0.1, 12.0, (40, 144)).astype(np.float32)  # > 10 m: invalid
        scans[rng.random(scans.shape) < 0.3] = 0.0
        scans[:10, :7] = 0.0  # runs at the start and end: wrap-around (or one-sided) fill
        scans[:10, -5:] = 0.0
        scans[10, :] = 0.0  # nothing valid: max_range everywhere
        scans[11, 0], scans[11, 1:] = 4.2, 0.0  # one valid beam
        scans[12, 3] = np.nan
        scans[12, 4] = np.inf
        scans[13, 5] = -1.0
        expected = fill_invalid_ranges(scans, lidar)
        got = fill_invalid_ranges_torch(torch.from_numpy(scans), 10.0, lidar.full_circle)
        np.testing.assert_allclose(got.numpy(), expected, rtol=1e-6, atol=0)
        assert np.all(expected[10] == 10.0) and np.all(expected[11] == np.float32(4.2))


def test_reconstruct_ranges_mean_and_seeded_sample_in_metres():
    torch.manual_seed(0)
    model = RangeVAE(latent_dim=4, num_beams=72, max_range=8.0).eval()
    z = torch.randn(2, 4)
    with torch.no_grad():
        beam_mean, beam_std = model.decode(z)
        mean = model.reconstruct_ranges(z)
        a = model.reconstruct_ranges(z, sample=True, generator=torch.Generator().manual_seed(1))
        b = model.reconstruct_ranges(z, sample=True, generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(mean, beam_mean * 8.0)
    assert torch.all((beam_mean > 0) & (beam_mean < 1)) and torch.all(beam_std >= 1e-3)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.allclose(a, mean)


# ----------------------------------------------------------------------------- both models


def small_models() -> list[torch.nn.Module]:
    torch.manual_seed(0)
    return [ImageVAE(latent_dim=K, image_config=SMALL_IMAGE), RangeVAE(latent_dim=K)]


def model_inputs(model: torch.nn.Module, num: int, seed: int = 0) -> torch.Tensor:
    if isinstance(model, RangeVAE):
        return torch.from_numpy(room_scans(num, noiseless(model.num_beams), seed))
    lidar = noiseless(360)
    images = occupancy_images(room_scans(num, lidar, seed), lidar, model.image_config)
    return torch.from_numpy(images[:, None].astype(np.float32))


@pytest.mark.parametrize("model", small_models(), ids=["image", "ranges"])
def test_encode_returns_mean_and_positive_std(model):
    model.eval()
    with torch.no_grad():
        mean, std = model.encode(model_inputs(model, 3))
    assert mean.shape == std.shape == (3, K)
    assert mean.dtype == std.dtype == torch.float32
    assert torch.all(std > 0) and torch.all(torch.isfinite(mean))
    assert not torch.allclose(mean[0], mean[1])  # different scans, different latents


@pytest.mark.parametrize("model", small_models(), ids=["image", "ranges"])
def test_forward_is_reproducible_with_a_generator(model):
    x = model_inputs(model, 2)
    model.eval()
    with torch.no_grad():
        a = model(x, generator=torch.Generator().manual_seed(5))
        b = model(x, generator=torch.Generator().manual_seed(5))
        c = model(x, generator=torch.Generator().manual_seed(6))
    assert isinstance(a, VAEOutput)
    torch.testing.assert_close(a.z, b.z, rtol=0, atol=0)
    torch.testing.assert_close(a.recon, b.recon, rtol=0, atol=0)
    assert not torch.allclose(a.z, c.z)
    eps = torch.randn(a.mean.shape, generator=torch.Generator().manual_seed(5))
    torch.testing.assert_close(a.z, a.mean + a.std * eps)


def test_kl_closed_form():
    zeros, ones = torch.zeros(3, 4), torch.ones(3, 4)
    torch.testing.assert_close(gaussian_kl(zeros, ones), torch.zeros(3))
    # KL(N(1, 1) || N(0, 1)) = 1/2 per dim; KL(N(0, 2^2) || N(0, 1)) = (4 - 1)/2 - log 2 per dim.
    torch.testing.assert_close(gaussian_kl(ones, ones), torch.full((3,), 2.0))
    expected = 4 * (1.5 - math.log(2.0))
    torch.testing.assert_close(gaussian_kl(zeros, 2 * ones), torch.full((3,), expected))
    reference = torch.distributions.kl_divergence(
        torch.distributions.Normal(torch.tensor([0.3, -1.2]), torch.tensor([0.5, 1.7])),
        torch.distributions.Normal(0.0, 1.0),
    ).sum()
    torch.testing.assert_close(
        gaussian_kl(torch.tensor([[0.3, -1.2]]), torch.tensor([[0.5, 1.7]]))[0], reference
    )


def test_bernoulli_reconstruction_term_is_the_bce_sum_per_image():
    model = ImageVAE(image_config=SMALL_IMAGE)
    logits = torch.tensor([[[[2.0, -1.0], [0.0, 3.0]]], [[[0.5, 0.5], [-2.0, -4.0]]]])
    target = torch.tensor([[[[1.0, 0.0], [1.0, 0.0]]], [[[0.0, 1.0], [1.0, 0.0]]]])

    def log_sigmoid(v: float) -> float:
        return -math.log1p(math.exp(-v))

    expected = [
        sum(
            log_sigmoid(v) if t else log_sigmoid(-v)
            for v, t in zip(logits[n].flatten().tolist(), target[n].flatten().tolist(), strict=True)
        )
        for n in range(2)
    ]
    got = model.reconstruction_log_likelihood((logits,), target)
    torch.testing.assert_close(got, torch.tensor(expected))


def test_gaussian_reconstruction_term_is_summed_over_beams():
    model = RangeVAE(num_beams=72)
    beam_mean = torch.tensor([[0.2, 0.5, 0.9]])
    beam_std = torch.tensor([[0.1, 0.05, 0.3]])
    target = torch.tensor([[0.25, 0.5, 0.3]])
    expected = sum(
        -0.5 * ((t - m) / s) ** 2 - math.log(s) - 0.5 * math.log(2 * math.pi)
        for m, s, t in zip(
            beam_mean[0].tolist(), beam_std[0].tolist(), target[0].tolist(), strict=True
        )
    )
    got = model.reconstruction_log_likelihood((beam_mean, beam_std), target)
    torch.testing.assert_close(got, torch.tensor([expected]))


@pytest.mark.parametrize("model", small_models(), ids=["image", "ranges"])
def test_negative_elbo_is_reconstruction_plus_beta_kl(model):
    x = model_inputs(model, 4)
    model.eval()
    with torch.no_grad():
        out = model(x, generator=torch.Generator().manual_seed(0))
        losses = {
            beta: negative_elbo(model, x, beta, generator=torch.Generator().manual_seed(0))
            for beta in (0.0, 1.0, 3.0)
        }
    rec = -model.reconstruction_log_likelihood(out.recon, out.target).mean()
    kl = gaussian_kl(out.mean, out.std).mean()
    loss, parts = losses[1.0]
    assert isinstance(parts, ELBOParts) and loss.ndim == 0 and loss.dtype == torch.float32
    torch.testing.assert_close(parts.reconstruction, rec)
    torch.testing.assert_close(parts.kl, kl)
    torch.testing.assert_close(loss, rec + kl)
    torch.testing.assert_close(losses[0.0][0], rec)
    torch.testing.assert_close(losses[3.0][0], rec + 3.0 * kl)
    assert kl > 0 and rec > 0
    with pytest.raises(ValueError, match="beta"):
        negative_elbo(model, x, -1.0)


@pytest.mark.parametrize("model", small_models(), ids=["image", "ranges"])
def test_loss_decreases_on_a_tiny_room_dataset(model):
    x = model_inputs(model, 8, seed=3)
    model.train()
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses = []
    for _ in range(16):
        loss, _ = negative_elbo(model, x, generator=torch.Generator().manual_seed(0))
        losses.append(loss.item())
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    assert all(math.isfinite(v) for v in losses)
    assert losses[-1] < 0.9 * losses[0], losses


def test_pooling_before_relu_equals_the_papers_order():
    torch.manual_seed(0)
    model = ImageVAE(latent_dim=K, image_config=SMALL_IMAGE)
    layers = list(model.encoder)
    assert isinstance(layers[2], torch.nn.MaxPool2d) and isinstance(layers[3], torch.nn.ReLU)
    papers = torch.nn.Sequential(layers[0], layers[1], layers[3], layers[2], *layers[4:])
    x = model_inputs(model, 3)
    grads = []
    for encoder in (model.encoder, papers):
        model.zero_grad()
        out = encoder(x)
        out.square().sum().backward()
        grads.append((out.detach(), [p.grad.clone() for p in model.encoder.parameters()]))
    torch.testing.assert_close(grads[0][0], grads[1][0], rtol=0, atol=0)
    for ours, theirs in zip(grads[0][1], grads[1][1], strict=True):
        torch.testing.assert_close(ours, theirs)


@pytest.mark.parametrize("bf16", [False, True])
@pytest.mark.parametrize("grad_enabled", [True, False])
def test_summed_bias_grad_transposed_conv_equals_the_stock_layer(bf16, grad_enabled):
    torch.manual_seed(0)
    stock = torch.nn.ConvTranspose2d(8, 4, 3, stride=2, padding=1, output_padding=1)
    stock.bias.data.uniform_(-1.0, 1.0)
    ours = ConvTranspose2dSummedBiasGrad(8, 4, 3, stride=2, padding=1, output_padding=1)
    ours.load_state_dict(stock.state_dict())
    x = torch.randn(2, 8, 6, 6).contiguous(memory_format=torch.channels_last)
    grad = torch.randn(2, 4, 12, 12)
    results = []
    for layer in (stock, ours):
        layer.zero_grad()
        inp = x.clone().requires_grad_(grad_enabled)
        with (
            torch.set_grad_enabled(grad_enabled),
            torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16),
        ):
            out = layer(inp)
        assert out.dtype == (torch.bfloat16 if bf16 else torch.float32)
        if grad_enabled:
            out.float().backward(grad)
            assert layer.weight.grad.dtype == layer.bias.grad.dtype == torch.float32
            results.append((out.float(), inp.grad, layer.weight.grad, layer.bias.grad))
        else:
            results.append((out.float(),))
    tolerance = {"rtol": 1e-2, "atol": 1e-2} if bf16 else {"rtol": 1e-5, "atol": 1e-5}
    for mine, theirs in zip(*results, strict=True):
        torch.testing.assert_close(mine, theirs, **tolerance)
    with pytest.raises(ValueError, match="output size"):  # checked as in the stock layer
        ours(x, output_size=[5, 5])


def test_channels_last_and_bf16_autocast_match_fp32():
    torch.manual_seed(0)
    model = ImageVAE(latent_dim=K, image_config=SMALL_IMAGE).eval()
    x = model_inputs(model, 4)
    with torch.no_grad():
        mean, std = model.encode(x)
        loss, _ = negative_elbo(model, x, generator=torch.Generator().manual_seed(0))
        model.to(memory_format=torch.channels_last)
        x_cl = x.contiguous(memory_format=torch.channels_last)
        mean_cl, std_cl = model.encode(x_cl)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            mean_bf, std_bf = model.encode(x_cl)
            out = model(x_cl, generator=torch.Generator().manual_seed(0))
            loss_bf, parts = negative_elbo(model, x_cl, generator=torch.Generator().manual_seed(0))
    assert out.recon[0].is_contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(mean_cl, mean, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(std_cl, std, rtol=1e-4, atol=1e-5)
    assert mean_bf.dtype == std_bf.dtype == out.recon[0].dtype == torch.float32
    assert loss_bf.dtype == parts.reconstruction.dtype == parts.kl.dtype == torch.float32
    torch.testing.assert_close(mean_bf, mean, rtol=0.1, atol=0.05)
    assert abs(loss_bf.item() - loss.item()) < 0.02 * loss.item()


def test_bf16_training_step_runs_for_the_range_vae():
    torch.manual_seed(0)
    model = RangeVAE(latent_dim=K).train()
    x = model_inputs(model, 4)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        loss, _ = negative_elbo(model, x)
    loss.backward()
    assert loss.dtype == torch.float32 and math.isfinite(loss.item())
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in model.parameters())


# ----------------------------------------------------------------------------- protocol, registry


class RoomScanEnv(gym.Env):
    """No simulator: seeded scans of random rectangular rooms, some beams invalid (0.0)."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, num_beams: int = 144) -> None:
        self.lidar = noiseless(num_beams)
        self.observation_space = spaces.Box(0.0, 10.0, shape=(num_beams,), dtype=np.float32)
        self.action_space = spaces.Box(-2, 2, (2,), np.float32)

    def _obs(self) -> np.ndarray:
        return room_scans(1, self.lidar, int(self.np_random.integers(1 << 30)))[0]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs(), {}

    def step(self, action):
        return self._obs(), 0.0, False, False, {}


@pytest.mark.parametrize("kind", ["image", "ranges"])
def test_models_run_inside_latent_observation(kind):
    torch.manual_seed(0)
    model = ImageVAE(latent_dim=K) if kind == "image" else RangeVAE(latent_dim=K, num_beams=144)
    model.train()  # the adapter puts it in eval mode
    encoder = resolve_encoder(model)
    assert isinstance(encoder, TorchEncoder) and encoder.input_kind == kind
    env = LatentObservation(RoomScanEnv(), encoder=model)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (K,) and obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert not model.training
    scan = RoomScanEnv().reset(seed=0)[0][None]
    if kind == "image":
        x = torch.from_numpy(occupancy_images(scan, noiseless(144))[:, None].astype(np.float32))
    else:
        x = torch.from_numpy(scan)
    with torch.no_grad():
        expected = model.encode(x)[0][0].numpy()
    np.testing.assert_allclose(obs, expected, rtol=1e-5, atol=1e-6)
    obs2, *_ = env.step(env.action_space.sample())
    assert obs2.shape == (K,) and not np.allclose(obs, obs2)


def test_range_vae_beam_count_is_checked_against_the_env():
    with pytest.raises(ValueError, match="144"):
        LatentObservation(RoomScanEnv(144), encoder=RangeVAE(num_beams=72))


@pytest.mark.parametrize(
    ("architecture", "params"),
    [
        ("image-vae", {"latent_dim": 8, "image_config": {"size": 64, "extent": 16.0}}),
        ("image-vae", {"latent_dim": 4, "image_config": {"size": 64}, "coordinate_channels": True}),
        ("range-vae", {"latent_dim": 5, "num_beams": 360, "max_range": 6.0, "full_circle": False}),
    ],
)
def test_build_model_round_trips_through_json(architecture, params):
    torch.manual_seed(0)
    model = build_model(architecture, **params)
    assert model.architecture == architecture
    sidecar = json.loads(json.dumps({"architecture": model.architecture, **model.config()}))
    rebuilt = build_model(sidecar.pop("architecture"), **sidecar)
    assert type(rebuilt) is type(model) and rebuilt.config() == model.config()
    assert rebuilt.latent_dim == params["latent_dim"]
    rebuilt.load_state_dict(model.state_dict())  # strict: same parameter names and shapes
    x = model_inputs(model, 2)
    model.eval()
    rebuilt.eval()
    with torch.no_grad():
        torch.testing.assert_close(rebuilt.encode(x), model.encode(x))


def test_build_model_errors_name_the_problem():
    with pytest.raises(ValueError, match="known: \\['image-vae', 'range-vae'\\]"):
        build_model("image_vae")
    with pytest.raises(TypeError, match="latent_size"):
        build_model("range-vae", latent_size=8)
    with pytest.raises(TypeError, match="siz"):
        build_model("image-vae", image_config={"siz": 64})
    with pytest.raises(TypeError, match="latent_dim"):
        build_model("range-vae", latent_dim=8.0)
    with pytest.raises(ValueError, match="latent_dim"):
        build_model("image-vae", latent_dim=0)
    with pytest.raises(TypeError, match="full_circle"):
        build_model("range-vae", full_circle=1)


def test_torch_encoder_runs_image_encoders_channels_last_with_the_same_latents():
    torch.manual_seed(0)
    model = ImageVAE(latent_dim=K, image_config=SMALL_IMAGE).eval()
    x = model_inputs(model, 4)
    with torch.no_grad():
        mean, std = model.encode(x)
    encoder = TorchEncoder(model, precision="fp32")
    assert encoder.precision == "fp32"
    conv = next(m for m in model.encoder if isinstance(m, torch.nn.Conv2d) and m.in_channels > 1)
    assert conv.weight.is_contiguous(memory_format=torch.channels_last)
    mean_cl, std_cl = encoder.encode(x.numpy())
    np.testing.assert_allclose(mean_cl, mean.numpy(), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(std_cl, std.numpy(), rtol=1e-4, atol=1e-5)


def test_soft_occupancy_is_the_gaussian_of_the_distance_to_the_nearest_occupied_pixel():
    scipy_ndimage = pytest.importorskip("scipy.ndimage")
    images = np.random.default_rng(0).random((3, 1, 40, 40)) < 0.01
    sigma = 1.5
    soft = soft_occupancy(torch.from_numpy(images), sigma).numpy()
    distance = np.stack([scipy_ndimage.distance_transform_edt(~im[0]) for im in images])[:, None]
    exact = np.exp(-(distance**2) / (2 * sigma**2))
    window = distance <= math.ceil(3 * sigma)  # offsets within the window along each axis
    np.testing.assert_allclose(soft[window], exact[window], atol=1e-6)
    assert np.all(soft[images] == 1.0) and np.all(soft[distance > 2 * math.ceil(3 * sigma)] == 0)
    assert torch.equal(
        soft_occupancy(torch.from_numpy(images), 0.0), torch.from_numpy(images).float()
    )


def test_a_soft_target_changes_the_likelihood_not_the_encoder_input():
    model = ImageVAE(latent_dim=4, image_config=OccupancyImageConfig(size=64))
    images = torch.from_numpy(np.random.default_rng(1).random((2, 1, 64, 64)) < 0.02).float()
    generator = torch.Generator().manual_seed(0)
    plain, _ = negative_elbo(model.eval(), images, generator=generator)
    generator = torch.Generator().manual_seed(0)
    same, _ = negative_elbo(model, images, generator=generator, target=images)
    generator = torch.Generator().manual_seed(0)
    soft, _ = negative_elbo(model, images, generator=generator, target=soft_occupancy(images, 2.0))
    assert torch.equal(plain, same) and not torch.isclose(plain, soft)


def test_the_focal_factor_scales_each_pixel_by_the_probability_missed():
    model = ImageVAE(latent_dim=4, image_config=OccupancyImageConfig(size=64))
    logits = torch.linspace(-6.0, 6.0, 4096).reshape(1, 1, 64, 64)
    target = (torch.arange(4096).reshape(1, 1, 64, 64) % 3 == 0).float()
    gamma = 2.0
    got = model.reconstruction_log_likelihood((logits,), target, focal_gamma=gamma)
    p = torch.sigmoid(logits)
    p_target = torch.where(target == 1, p, 1 - p)
    bce = -(target * torch.log(p) + (1 - target) * torch.log(1 - p))
    expected = -((1 - p_target) ** gamma * bce).sum(dim=(1, 2, 3))
    torch.testing.assert_close(got, expected, rtol=1e-5, atol=1e-5)
    plain = model.reconstruction_log_likelihood((logits,), target)
    assert torch.equal(
        model.reconstruction_log_likelihood((logits,), target, focal_gamma=0.0), plain
    )
    assert float(got) > float(plain)  # every factor is below 1: less negative log-likelihood


def test_the_focal_factor_is_for_the_image_vae():
    model = RangeVAE(latent_dim=4, num_beams=32, max_range=5.0)
    with pytest.raises(ValueError, match="focal_gamma is for the image VAE"):
        negative_elbo(model, torch.rand(2, 32) * 5.0, focal_gamma=2.0)
