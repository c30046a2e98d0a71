"""Bring your own encoder: benchmark it and train the paper's agent on its latent.

The encoder here is a Fourier encoder of one's own, defined in this file: the scan's lowest
spatial frequencies (a fixed linear map, nothing to fit), with a low-pass reconstruction. Its
spec is ``bring_your_own_encoder:FourierRangeEncoder`` (``module:attribute``; the class is
called without arguments), importable wherever this file's folder is on the path. The script

1. runs the paper's experiment (:func:`lidar_nav_envs.experiment.run_experiment`) with the
   encoder as a setup of its own (``fourier``, an
   :class:`~lidar_nav_envs.experiment.EncoderSetup`), trained beside the bundled ``range-vae``
   and with its own learned pole-blind control ``fourier-pole-blind`` (the same encoder, the
   target pole left out of the scans): 3 setups (``range-vae``, ``fourier``,
   ``fourier-pole-blind``) x 2 seeds x 4,000 env steps by default, an evaluation of 10 episodes
   every 1,000 steps, about two minutes per setup on one CPU core (six for the three);
2. benchmarks the encoder beside ``range-vae-simple-k16`` on a small dataset it collects
   (:func:`lidar_nav_envs.encoder_eval.bench_encoders`: reconstruction FP / FN / MSE, the
   pole metrics, the linear probes) with the experiment's RL success in the same table;
3. prints the tables and where the results are.

Run from the repository root::

    .venv/bin/python examples/bring_your_own_encoder.py --out runs/byo-encoder

The same from the shell (``PYTHONPATH`` makes the encoder importable)::

    export PYTHONPATH=examples
    lidar-nav experiment --setups range-vae \\
        --setup fourier=bring_your_own_encoder:FourierRangeEncoder \\
        --seeds 2 --steps 4000 --epoch-steps 1000 --eval-episodes 10 \\
        --out runs/byo-encoder/experiment
    lidar-nav collect --preset simple --rooms 12 --trajectories 4 --max-steps 20 \\
        --out runs/byo-encoder/data
    lidar-nav bench-encoders --dataset runs/byo-encoder/data \\
        --encoders bring_your_own_encoder:FourierRangeEncoder,range-vae-simple-k16 \\
        --rl-results runs/byo-encoder/experiment --out runs/byo-encoder/encoders

A low-pass encoder keeps the room's shape and loses the 0.2 m target pole (a few beams wide):
expect its agent to do no better than its pole-blind control.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from lidar_nav_envs.datasets import collect, preset
from lidar_nav_envs.encoder_eval import bench_encoders, results_markdown
from lidar_nav_envs.experiment import SETUPS, EncoderSetup, run_experiment
from lidar_nav_envs.preprocessing import fill_invalid_ranges, occupancy_images
from lidar_nav_envs.rl import AgentConfig
from lidar_nav_envs.sensor import LidarConfig

SPEC = "bring_your_own_encoder:FourierRangeEncoder"
"""The encoder's spec: this file as a module, the class as its attribute."""

BESIDE = ("range-vae",)
"""The bundled setups trained beside it (``range-vae-simple-k16``'s latent)."""


class FourierRangeEncoder:
    """The lowest ``latent_dim`` real Fourier coefficients of the scan, over its beams.

    Invalid beams (``0.0``) are filled from their valid neighbours; in metres, latent 0 is the
    mean range minus half the lidar's ``max_range``, then the cosine and sine amplitudes of 1,
    2, ... cycles per revolution. Deterministic: ``std`` is zero.

    Args:
        lidar: the scans' sensor (default: the envs' 1,080-beam, 10 m lidar).
        latent_dim: coefficients kept (16: the mean and 7.5 frequencies, the shortest period
            about 45 degrees, far wider than the pole).
    """

    input_kind = "ranges"

    def __init__(self, lidar: LidarConfig | None = None, latent_dim: int = 16) -> None:
        self.lidar = lidar or LidarConfig()
        self.num_beams = self.lidar.num_beams  # the benchmark checks it against the dataset
        self.latent_dim = latent_dim

    def encode(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(N, num_beams)`` ranges in metres -> ``(mean, std)``, each ``(N, latent_dim)``."""
        spectrum = np.fft.rfft(fill_invalid_ranges(inputs, self.lidar), axis=1)
        spectrum *= 2.0 / self.num_beams  # amplitudes in metres
        parts = [spectrum[:, :1].real / 2 - self.lidar.max_range / 2]  # the mean, centred
        for k in range(1, self.latent_dim // 2 + 1):
            parts += [spectrum[:, k : k + 1].real, -spectrum[:, k : k + 1].imag]
        z = np.concatenate(parts, axis=1)[:, : self.latent_dim].astype(np.float32)
        return z, np.zeros_like(z)

    def reconstruct(self, inputs: np.ndarray, rng: np.random.Generator):
        """The low-pass scan (the latent decoded back to every beam), drawn as occupancy
        images; deterministic, so the sample is the expectation."""
        z, _ = self.encode(inputs)
        spectrum = np.zeros((len(z), self.num_beams // 2 + 1), dtype=np.complex128)
        spectrum[:, 0] = (z[:, 0] + self.lidar.max_range / 2) * 2
        for i, k in enumerate(range(1, self.latent_dim // 2 + 1)):
            if 1 + 2 * i < self.latent_dim:
                spectrum[:, k] += z[:, 1 + 2 * i]
            if 2 + 2 * i < self.latent_dim:
                spectrum[:, k] -= 1j * z[:, 2 + 2 * i]
        ranges = np.fft.irfft(spectrum * (self.num_beams / 2.0), n=self.num_beams, axis=1)
        images = occupancy_images(ranges, self.lidar)
        return images, images.astype(np.float32)


STATED_AGENT = AgentConfig(total_steps=4_000, epoch_steps=1_000, eval_episodes=10)
"""The stated budget's agent: 4,000 env steps per seed, an evaluation of 10 episodes every
1,000 (the paper's experiment trains 30,000 and more; at this budget no setup is solved)."""


@dataclass(frozen=True)
class Budget:
    """What the example trains and scores.

    Attributes:
        agent: the agent config of every setup (its ``total_steps``: env steps per seed).
        seeds: seeds per setup.
        rooms: rooms of the collected dataset (4 trajectories of 20 targets each).
        max_scans: at most this many scans per split in the benchmark (``None``: all).
        workers: jobs trained at the same time (one per setup with the batched engine).
    """

    agent: AgentConfig = STATED_AGENT
    seeds: tuple[int, ...] = (0, 1)
    rooms: int = 12
    max_scans: int | None = None
    workers: int = 1


def bring_your_own_encoder(out: Path, budget: Budget = Budget()) -> dict:
    """The experiment, then the benchmark with its RL column; returns the benchmark's results."""
    # The experiment's jobs import the encoder by its spec, in worker processes too.
    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)

    experiment = out / "experiment"
    print(
        f"experiment: fourier ({SPEC}) and its control fourier-pole-blind beside "
        f"{', '.join(BESIDE)}, {len(budget.seeds)} seeds x {budget.agent.total_steps:,} env "
        f"steps -> {experiment}",
        flush=True,
    )
    run_experiment(
        experiment,
        setups={name: SETUPS[name] for name in BESIDE},
        encoder_setups=[EncoderSetup("fourier", SPEC)],
        seeds=budget.seeds,
        base=budget.agent,
        workers=budget.workers,
        progress=False,
        device="cpu",
    )
    print((experiment / "summary.md").read_text())

    data = out / "data"
    if not (data / "manifest.json").exists():
        print(f"collecting a small dataset into {data} ({budget.rooms} rooms) ...", flush=True)
        collect(preset("simple", rooms=budget.rooms, trajectories_per_room=4, max_steps=20), data)
    results = bench_encoders(
        data,
        [SPEC, "range-vae-simple-k16"],
        out / "encoders",
        max_scans=budget.max_scans,
        rl_results=experiment,
        progress=False,
    )
    print(results_markdown(results))
    print(
        f"results: {experiment} (curves.png, summary.md) and {out / 'encoders'} (results.md, "
        "reconstructions.png, errors.png)"
    )
    return results


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", default="runs/byo-encoder", help="the results' folder (default: %(default)s)"
    )
    parser.add_argument("--steps", type=int, default=STATED_AGENT.total_steps, help="per seed")
    args = parser.parse_args(argv)
    agent = replace(STATED_AGENT, total_steps=args.steps)
    bring_your_own_encoder(Path(args.out), Budget(agent=agent))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
