"""What changes numbers: each machine-dependent choice varied alone, and the difference it makes.

Usage::

    python speed/numerics.py            # writes results/numerics.{md,json}
    python speed/numerics.py --quick    # 64 scans, 200 env steps, prints only

On seeded SimpleRoom-v0 scans (analytic backend; episode ``i`` reset with seed ``i``), the
posterior-mean latents of the bundled encoders ``range-vae-simple-k16``,
``range-vae-simple-k16-small-objects-x20`` and ``image-vae-simple-k16``, and the actions of a
seeded actor of the TD3 engines' shape (2 x 128 ReLU units, tanh, times the 2 m action box) on
each encoder's latents, are computed with the package's choices (fp32, one torch thread,
batches of 256) and with one choice changed:

- the precision: bf16 autocast (where the CPU lacks AVX512-BF16 and AMX, torch emulates it:
  slower, and the same rounding to bf16);
- torch's intra-op threads: 2;
- the encoder's batch: one scan per call;
- the CPU features torch's kernels use: AVX2 instead of the best the CPU has
  (``ATEN_CPU_CAPABILITY=avx2``, ``ONEDNN_MAX_CPU_ISA=AVX2``, ``MKL_ENABLE_INSTRUCTIONS=AVX2``);
- the BLAS's kernels alone (``MKL_ENABLE_INSTRUCTIONS=AVX2``: the matrix products of the actor
  and of the encoders' dense layers);
- numba off (``LIDAR_NAV_NO_NUMBA=1``): the numpy references of the ray casts, on the scans,
  rewards and outcomes of seeded random walks in SimpleRoom-v0 and ClutteredRoom-v0.

Each variant that needs its own process start (the environment variables) runs in one, with the
baseline recomputed in a process of its own. Reported: the largest and the mean absolute
difference to the baseline, or "bit-identical".
"""

from __future__ import annotations

import argparse
import itertools
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from _record import ROOT, command_line, machine, publish

ENCODERS = (
    "range-vae-simple-k16",
    "range-vae-simple-k16-small-objects-x20",
    "image-vae-simple-k16",
)
ENVS = ("SimpleRoom-v0", "ClutteredRoom-v0")
KINDS = ("latents", "actions", "gradients")
BATCH = 256
ACTOR_SEED = 7
AVX2 = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
}
PROCESS_VARIANTS = {
    "baseline": {},
    "cpu-avx2": AVX2,
    "blas-avx2": {"MKL_ENABLE_INSTRUCTIONS": "AVX2"},
    "numba-off": {"LIDAR_NAV_NO_NUMBA": "1"},
}
"""Variants that need a process of their own (environment variables read at start-up)."""


def seeded_scans(count: int) -> np.ndarray:
    """The first scan of SimpleRoom-v0's episodes ``0..count-1`` (analytic backend), metres."""
    import gymnasium as gym

    import lidar_nav_envs  # noqa: F401

    env = gym.make("SimpleRoom-v0", backend="analytic")
    scans = np.stack([env.reset(seed=i)[0] for i in range(count)]).astype(np.float32)
    env.close()
    return scans


def latents(name: str, scans: np.ndarray, *, precision: str = "fp32", batch: int = BATCH):
    """The encoder's posterior means of ``scans`` in batches of ``batch``."""
    import gymnasium as gym
    from lidar_nav_envs.wrappers.latent import LatentPipeline

    lidar = gym.make("SimpleRoom-v0", backend="analytic").unwrapped.lidar
    pipeline = LatentPipeline(name, lidar, "mean", precision)
    rng = np.random.default_rng(0)  # unused by the mean
    parts = [pipeline(scans[i : i + batch], rng) for i in range(0, len(scans), batch)]
    return np.concatenate(parts).astype(np.float32)


def actions(features: np.ndarray) -> np.ndarray:
    """A seeded actor of the engines' shape on ``features``: metres, robot frame."""
    return _actor(features, gradient=False)


def gradient(features: np.ndarray) -> np.ndarray:
    """The gradient of that actor's weights for the mean squared action over ``features``
    (what a TD3 update sums over its batch)."""
    return _actor(features, gradient=True)


def _actor(features: np.ndarray, *, gradient: bool) -> np.ndarray:
    import torch

    generator = torch.Generator().manual_seed(ACTOR_SEED)
    sizes = [features.shape[1], 128, 128, 2]
    weights = [
        (torch.randn(b, a, generator=generator) / a**0.5).requires_grad_(gradient)
        for a, b in itertools.pairwise(sizes)
    ]
    x = torch.from_numpy(features)
    with torch.set_grad_enabled(gradient):
        for k, weight in enumerate(weights):
            x = x @ weight.T
            x = torch.relu(x) if k < len(weights) - 1 else 2.0 * torch.tanh(x)
        if not gradient:
            return x.numpy()
        (x**2).mean().backward()
    return torch.cat([w.grad.flatten() for w in weights]).numpy()


def walk(env_id: str, steps: int) -> dict[str, np.ndarray]:
    """Scans, rewards and ends of a seeded random walk (analytic backend)."""
    import gymnasium as gym

    import lidar_nav_envs  # noqa: F401

    env = gym.make(env_id, backend="analytic", goal_in_observation=False)
    rng = np.random.default_rng(3)
    scan, _ = env.reset(seed=3)
    scans, rewards, ends = [scan], [], []
    for _ in range(steps):
        scan, reward, terminated, truncated, _ = env.step(rng.uniform(-2, 2, 2).astype(np.float32))
        rewards.append(reward)
        ends.append(terminated or truncated)
        if terminated or truncated:
            scan, _ = env.reset(seed=int(rng.integers(2**31)))
        scans.append(scan)
    env.close()
    return {
        "scans": np.stack(scans).astype(np.float32),
        "rewards": np.asarray(rewards, dtype=np.float64),
        "ends": np.asarray(ends, dtype=bool),
    }


def worker(variant: str, scans_path: str, out_path: str, steps: int) -> None:
    """Runs in the variant's process: writes what it computed to ``out_path`` (npz)."""
    import torch

    torch.set_num_threads(1)
    arrays: dict[str, np.ndarray] = {}
    if variant in ("baseline", "numba-off"):
        for env_id in ENVS:
            for key, value in walk(env_id, steps).items():
                arrays[f"walk/{env_id}/{key}"] = value
    if variant != "numba-off":
        scans = np.load(scans_path)
        for name in ENCODERS:
            found = {"fp32": latents(name, scans)}
            if variant == "baseline":
                found["bf16"] = latents(name, scans, precision="bf16")
                found["batch-1"] = latents(name, scans, batch=1)
            if variant == "baseline":  # encoder and actor on two threads
                torch.set_num_threads(2)
                found["threads-2"] = two = latents(name, scans)
                arrays[f"actions/{name}/threads-2"] = actions(two)
                arrays[f"gradients/{name}/threads-2"] = gradient(two)
                torch.set_num_threads(1)
            for key, value in found.items():
                arrays[f"latents/{name}/{key}"] = value
                arrays.setdefault(f"actions/{name}/{key}", actions(value))
                arrays.setdefault(f"gradients/{name}/{key}", gradient(value))
    np.savez(out_path, **arrays)


def run_process(variant: str, scans_path: Path, folder: Path, steps: int) -> dict[str, np.ndarray]:
    out = folder / f"{variant}.npz"
    env = {**os.environ, **PROCESS_VARIANTS[variant], "LIDAR_NAV_FAST_CPU": "0"}
    command = [sys.executable, __file__, "--worker", variant, str(scans_path), str(out), str(steps)]
    done = subprocess.run(command, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{variant}: the worker failed:\n{done.stderr[-2000:]}")
    with np.load(out) as data:
        return {key: data[key] for key in data.files}


def difference(a: np.ndarray, b: np.ndarray) -> dict[str, float | bool]:
    a64, b64 = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    gap = np.abs(a64 - b64)
    return {
        "identical": bool(np.array_equal(a, b)),
        "max": float(gap.max(initial=0.0)),
        "mean": float(gap.mean()) if gap.size else 0.0,
    }


def words(found: dict[str, float | bool]) -> str:
    if found["identical"]:
        return "bit-identical"
    return f"max {found['max']:.1e}, mean {found['mean']:.1e}"


def verdict(found: list[dict[str, float | bool]]) -> str:
    return "only speed (bit-identical here)" if all(f["identical"] for f in found) else "numbers"


ROWS = {
    "bf16": (
        "precision bf16 instead of fp32",
        "fp32 unless asked for (never by the CPU); recorded",
    ),
    "threads-2": (
        "torch threads: 2 instead of 1",
        "`AgentConfig.torch_threads` (1), set while training; recorded",
    ),
    "batch-1": (
        "encoder batch: 1 scan instead of 256",
        "fixed by the config (`num_envs` per vector step, the evaluation episodes)",
    ),
    "cpu-avx2": (
        "CPU features: AVX2 kernels instead of the CPU's best",
        "not chosen by the package; the CPU's flags are recorded",
    ),
    "blas-avx2": (
        "BLAS (torch's MKL) kernels: AVX2 instead of the CPU's best",
        "not chosen by the package; torch's version is recorded",
    ),
}
"""The variants of the torch computations: what changes, what the package does about it."""


def table(figures: dict, scans: int, steps: int, env_words: str) -> str:
    lines = [
        "# Machine-dependent choices, measured",
        "",
        f"Machine: {machine()}. Command: `{figures['command']}`. Baseline: fp32, one torch "
        f"thread, encoder batches of {BATCH}, numba on, the CPU's best kernels; each row changes "
        f"one of them. Latents: the posterior means of {scans} seeded SimpleRoom-v0 scans; "
        "actions: a seeded actor of the engines' shape on those latents (metres). "
        f"Env: {steps} seeded random steps of {env_words}.",
        "",
        "| choice | changes | what the package does | "
        + " | ".join(f"latents {n}" for n in ENCODERS)
        + " | actions (largest over the encoders) | actor gradient (largest) |",
        "|---|---|---|" + "---|" * (len(ENCODERS) + 2),
    ]
    for key, (choice, package) in ROWS.items():
        found = figures["latents"][key]
        cells = [words(found[n]) for n in ENCODERS]
        for kind in ("actions", "gradients"):
            worst = max(figures[kind][key].values(), key=lambda f: (not f["identical"], f["max"]))
            cells.append(words(worst))
        changes = verdict([f for kind in KINDS for f in figures[kind][key].values()])
        lines.append(f"| {choice} | {changes} | {package} | " + " | ".join(cells) + " |")
    walked = figures["numba"]
    cells = "; ".join(
        f"{env_id}: scans {words(walked[env_id]['scans'])}, rewards "
        f"{words(walked[env_id]['rewards'])}, ends {words(walked[env_id]['ends'])}"
        for env_id in ENVS
    )
    changes = verdict([f for env in walked.values() for f in env.values()])
    lines.append(
        f"| numba off (numpy ray casts) | {changes} | numba where installed "
        f"(`LIDAR_NAV_NO_NUMBA=1` switches it off); recorded | {cells} |" + " |" * len(ENCODERS)
    )
    lines.append(
        "| engine: stable-baselines3 instead of the batched engine | numbers | `engine` is part "
        "of the config; recorded | the same algorithm with other random streams and another "
        "summation order: other curves of the same quality (results/rl_engine_agreement.md) |"
        + " |"
        * len(ENCODERS)
    )
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="64 scans, 200 steps, no files")
    parser.add_argument("--scans", type=int, default=300, help="seeded scans to encode")
    parser.add_argument("--steps", type=int, default=2000, help="env steps per env (numba)")
    parser.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        variant, scans_path, out_path, steps = args.worker
        worker(variant, scans_path, out_path, int(steps))
        return 0
    count, steps = (64, 200) if args.quick else (args.scans, args.steps)
    with tempfile.TemporaryDirectory() as folder:
        scans_path = Path(folder) / "scans.npy"
        np.save(scans_path, seeded_scans(count))
        runs = {v: run_process(v, scans_path, Path(folder), steps) for v in PROCESS_VARIANTS}
    base = runs["baseline"]
    figures: dict = {"command": command_line(__file__), "scans": count, "steps": steps}
    figures.update({kind: {} for kind in KINDS})
    for key in ROWS:
        source = runs[key] if key in runs else base
        suffix = "fp32" if key in runs else key
        for kind in KINDS:
            figures[kind][key] = {
                name: difference(base[f"{kind}/{name}/fp32"], source[f"{kind}/{name}/{suffix}"])
                for name in ENCODERS
            }
    figures["numba"] = {
        env_id: {
            part: difference(
                base[f"walk/{env_id}/{part}"], runs["numba-off"][f"walk/{env_id}/{part}"]
            )
            for part in ("scans", "rewards", "ends")
        }
        for env_id in ENVS
    }
    text = table(figures, count, steps, " and ".join(ENVS))
    output = None if args.quick else ROOT / "results" / "numerics"
    publish(
        text, output, figures["command"], **{k: v for k, v in figures.items() if k != "command"}
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
