"""Image-VAE training speed on the CPU: plain fp32 against the fast settings, side by side.

Usage::

    python benchmarks/vae_training_speed.py            # writes results/vae_training_speed.{md,json}
    python benchmarks/vae_training_speed.py --quick    # fewer steps, prints only

Each variant runs in its own process (allocator settings only take effect at start-up) and
trains the paper's image VAE (k = 16) on the same batches of SimpleRoom occupancy images, from
the same initialisation. Reported: images per second (best of the timed rounds), the ratio to
plain fp32 measured in the same run, and the loss after the same steps (to show that the fast
path does not change what is learned).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lidar_nav_envs._runtime import fast_environment  # noqa: E402
from lidar_nav_envs.io import write_json, write_text  # noqa: E402

VARIANTS = {
    "plain fp32": {"bf16": False, "channels_last": False, "thp": False, "jemalloc": False},
    "+ huge pages": {"bf16": False, "channels_last": False, "thp": True, "jemalloc": False},
    "+ channels_last": {"bf16": False, "channels_last": True, "thp": True, "jemalloc": False},
    "+ bf16 autocast": {"bf16": True, "channels_last": True, "thp": True, "jemalloc": False},
    "+ jemalloc (the lidar-nav default)": {
        "bf16": True,
        "channels_last": True,
        "thp": True,
        "jemalloc": True,
    },
}


def worker(options: dict, steps: int, batch: int, threads: int) -> dict:
    """Runs inside the variant's process."""
    import numpy as np
    import torch

    import lidar_nav_envs  # noqa: F401
    from lidar_nav_envs.models import ImageVAE, negative_elbo
    from lidar_nav_envs.preprocessing import occupancy_images

    torch.set_num_threads(threads)
    import gymnasium as gym

    env = gym.make("SimpleRoom-v0", backend="analytic").unwrapped
    scans = []
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    while len(scans) < batch * 4:
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-0.5, 0.5, 2))
        scans.append(obs)
        if terminated or truncated:
            env.reset()
    images = torch.from_numpy(occupancy_images(np.stack(scans), env.lidar)).float()[:, None]
    torch.manual_seed(0)
    model = ImageVAE(latent_dim=16)
    if options["channels_last"]:
        model = model.to(memory_format=torch.channels_last)
        images = images.contiguous(memory_format=torch.channels_last)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    batches = [images[i * batch : (i + 1) * batch] for i in range(4)]
    times, losses = [], []
    for step in range(steps + 2):
        x = batches[step % 4]
        t0 = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=options["bf16"]):
            loss, _ = negative_elbo(model, x, generator=torch.Generator().manual_seed(step))
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        times.append(time.perf_counter() - t0)
        losses.append(loss.item())
    timed = sorted(times[2:])  # the first two steps warm up kernels and the allocator
    median = timed[len(timed) // 2]
    return {
        "images_per_s": batch / median,
        "best_images_per_s": batch / timed[0],
        "final_loss": float(np.mean(losses[-4:])),
        "first_loss": losses[0],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    steps = args.steps or (6 if args.quick else 24)
    if args.worker:
        print(json.dumps(worker(json.loads(args.worker), steps, args.batch, args.threads)))
        return 0
    results = {}
    for name, options in VARIANTS.items():
        env = {
            k: v
            for k, v in os.environ.items()
            if k not in ("LD_PRELOAD", "MALLOC_CONF", "THP_MEM_ALLOC_ENABLE")
        }
        env.update(fast_environment(huge_pages=options["thp"], jemalloc=options["jemalloc"]))
        if options["jemalloc"] and "LD_PRELOAD" not in env:
            print(f"{name}: skipped (libjemalloc.so.2 not installed)")
            continue
        out = subprocess.run(
            [
                sys.executable,
                __file__,
                "--worker",
                json.dumps(options),
                "--steps",
                str(steps),
                "--batch",
                str(args.batch),
                "--threads",
                str(args.threads),
            ],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        results[name] = json.loads(out.stdout.strip().splitlines()[-1])
        print(
            f"{name:38s} {results[name]['images_per_s']:6.1f} img/s  "
            f"loss after {steps} steps {results[name]['final_loss']:.1f}",
            flush=True,
        )
    base = results["plain fp32"]["images_per_s"]
    command = "python " + " ".join(
        shlex.quote(a) for a in [os.path.relpath(__file__, ROOT), *sys.argv[1:]]
    )
    lines = [
        "# Image-VAE training speed (CPU)",
        "",
        f"- date: {dt.date.today().isoformat()}",
        f"- machine: {platform.machine()}, {os.cpu_count()} cores; torch threads: {args.threads}",
        f"- command: `{command}`",
        f"- batch {args.batch}, {steps} timed steps per variant (median step), each variant in "
        "its own process, same initialisation and batches",
        "",
        "| variant | img/s | x plain fp32 | loss after the steps |",
        "|---|---:|---:|---:|",
    ]
    for name, r in results.items():
        lines.append(
            f"| {name} | {r['images_per_s']:.1f} | {r['images_per_s'] / base:.2f} | "
            f"{r['final_loss']:.1f} |"
        )
    table = "\n".join(lines) + "\n"
    print("\n" + table)
    if not args.quick:
        write_text(ROOT / "results" / "vae_training_speed.md", table)
        write_json(
            ROOT / "results" / "vae_training_speed.json",
            {
                "command": command,
                "steps": steps,
                "batch": args.batch,
                "threads": args.threads,
                "results": results,
            },
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
