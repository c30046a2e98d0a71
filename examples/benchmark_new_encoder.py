"""Benchmark your own encoder against the bundled VAEs (reconstruction, probes, Welch's test).

An encoder is any object with ``input_kind``, ``latent_dim`` and ``encode(inputs) -> (mean,
std)`` (see :mod:`lidar_nav_envs.encoders`); an optional ``reconstruct(inputs, rng) ->
(sample_images, expected_images)`` fills the FP / FN / MSE columns. This one is PCA on the
scan downsampled to 120 beams; its reconstruction is deterministic (sample = expectation).

Run from the repository root::

    .venv/bin/python examples/benchmark_new_encoder.py            # collects data/example-simple
    .venv/bin/python examples/benchmark_new_encoder.py --dataset data/simple --max-scans 2000

It writes ``results.md`` / ``.csv`` / ``.json``, ``reconstructions.png`` and ``errors.png`` into
``--out``. Bundled models that are not there yet (``lidar-nav export-vae`` adds them) are skipped
with the loader's message. The CLI does the same for named encoders::

    lidar-nav bench-encoders --dataset data/simple \\
        --encoders image-vae-simple-k16,range-vae-simple-k16 --out runs/encoders/simple
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from lidar_nav_envs.pretrained import metadata

from lidar_nav_envs.datasets import collect, load_split, preset
from lidar_nav_envs.encoder_eval import bench_encoders, results_markdown
from lidar_nav_envs.preprocessing import fill_invalid_ranges, occupancy_images
from lidar_nav_envs.sensor import LidarConfig

BUNDLED = ("image-vae-simple-k16", "range-vae-simple-k16")


class PCARangeEncoder:
    """PCA of the scan at ``beams`` evenly spaced beams (invalid beams filled first).

    Args:
        lidar: the dataset's sensor (beam count, range limit, full circle or not).
        latent_dim: principal components kept.
        beams: the downsampled beam count (a divisor of ``lidar.num_beams``).
    """

    input_kind = "ranges"

    def __init__(self, lidar: LidarConfig, latent_dim: int = 16, beams: int = 120) -> None:
        if lidar.num_beams % beams:
            raise ValueError(f"beams={beams} must divide the lidar's {lidar.num_beams} beams")
        self.lidar = lidar
        self.num_beams = lidar.num_beams  # the benchmark checks it against the dataset
        self.latent_dim = latent_dim
        self.step = lidar.num_beams // beams
        self.mean_: np.ndarray | None = None
        self.components_: np.ndarray | None = None  # (latent_dim, beams)
        self.scale_: np.ndarray | None = None  # per-component std, so latents are ~N(0, 1)

    def _downsample(self, ranges: np.ndarray) -> np.ndarray:
        filled = fill_invalid_ranges(ranges, self.lidar)  # average of the valid neighbours
        return filled.reshape(len(filled), -1, self.step).mean(axis=2)

    def fit(self, ranges: np.ndarray) -> PCARangeEncoder:
        """Principal components of the training scans (metres, 0.0 = invalid)."""
        x = self._downsample(ranges).astype(np.float64)
        self.mean_ = x.mean(axis=0)
        _, singular, vt = np.linalg.svd(x - self.mean_, full_matrices=False)
        self.components_ = vt[: self.latent_dim]
        self.scale_ = singular[: self.latent_dim] / np.sqrt(max(len(x) - 1, 1)) + 1e-9
        return self

    def encode(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.components_ is None:
            raise RuntimeError("call fit(train_ranges) first")
        z = (self._downsample(inputs) - self.mean_) @ self.components_.T / self.scale_
        return z.astype(np.float32), np.zeros_like(z, dtype=np.float32)

    def reconstruct(self, inputs: np.ndarray, rng: np.random.Generator):
        """Decode the latent (the encoder's mean) back to 1080 ranges, drawn as images."""
        z, _ = self.encode(inputs)
        coarse = (z * self.scale_) @ self.components_ + self.mean_  # (N, beams) metres
        # Back to every beam: periodic linear interpolation between the coarse beam centres.
        fine = np.arange(self.lidar.num_beams)
        centres = np.arange(coarse.shape[1]) * self.step + (self.step - 1) / 2
        period = self.lidar.num_beams if self.lidar.full_circle else None
        ranges = np.stack([np.interp(fine, centres, row, period=period) for row in coarse])
        images = occupancy_images(ranges, self.lidar)
        return images, images.astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="data/example-simple", help="dataset folder")
    parser.add_argument(
        "--out", default="runs/encoders/example", help="results folder (default: %(default)s)"
    )
    parser.add_argument("--max-scans", type=int, default=None, help="at most per split")
    parser.add_argument("--latent-dim", type=int, default=16)
    args = parser.parse_args()

    data = Path(args.dataset)
    if not (data / "manifest.json").exists():
        print(f"collecting a small dataset into {data} (12 rooms) ...", flush=True)
        collect(preset("simple", rooms=12, trajectories_per_room=4, max_steps=20), data)

    train = load_split(data, "train")
    encoders: list[object] = [
        PCARangeEncoder(train.lidar_config(), latent_dim=args.latent_dim).fit(train.ranges)
    ]
    for name in BUNDLED:
        try:
            metadata(name)
        except KeyError as error:  # not bundled (yet): say so and go on without it
            print(f"skipping {name}: {error.args[0]}")
            continue
        encoders.append(name)

    results = bench_encoders(data, encoders, args.out, max_scans=args.max_scans)
    print(results_markdown(results))
    print(f"figures: {results['files'].get('reconstructions')}, {results['files'].get('errors')}")


if __name__ == "__main__":
    main()
