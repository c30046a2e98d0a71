"""Frozen image-encoder speed on the CPU: memory format and allocator, side by side.

Usage::

    python speed/image_encoding.py            # writes results/image_encoding.{md,json}
    python speed/image_encoding.py --quick    # fewer batches, prints only

What the TD3 engine pays per vector step on an image latent: the bundled ``image-vae-simple-k16``
encoder's posterior mean of a batch of SimpleRoom-v0 occupancy images (default 24: 3 stacked
seeds x 8 envs), float32, one torch thread. Each variant runs in its own process (allocator
settings only take effect at start-up): the default allocator or jemalloc with huge pages (what
``lidar-nav`` sets up for its torch commands), and the default (NCHW) or the channels-last
memory format (what :class:`~lidar_nav_envs.models.TorchEncoder` uses for image encoders).
Reported: milliseconds per image (median of the timed batches, best of the rounds), the ratio to
the plain variant in the same run, and the largest latent difference to it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from _record import ROOT, command_line, machine, publish, round_ratios, run_variant

VARIANTS = {
    "plain (NCHW, default allocator)": {"channels_last": False, "fast_allocator": False},
    "channels-last": {"channels_last": True, "fast_allocator": False},
    "jemalloc + huge pages": {"channels_last": False, "fast_allocator": True},
    "channels-last + jemalloc + huge pages (lidar-nav's)": {
        "channels_last": True,
        "fast_allocator": True,
    },
}


def worker(options: dict, batches: int, batch: int) -> dict:
    """Runs inside the variant's process."""
    import gymnasium as gym
    import numpy as np
    import torch

    import lidar_nav_envs  # noqa: F401  (registers the envs)
    from lidar_nav_envs import pretrained
    from lidar_nav_envs.preprocessing import occupancy_images

    torch.set_num_threads(1)
    env = gym.make("SimpleRoom-v0", backend="analytic").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    scans = []
    while len(scans) < batch:
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-0.5, 0.5, 2))
        scans.append(obs)
        if terminated or truncated:
            env.reset()
    images = torch.from_numpy(occupancy_images(np.stack(scans), env.lidar)).float()[:, None]
    model = pretrained.load("image-vae-simple-k16").eval()
    if options["channels_last"]:
        model = model.to(memory_format=torch.channels_last)
        images = images.contiguous(memory_format=torch.channels_last)
    times = []
    with torch.inference_mode():
        for _ in range(batches + 2):
            start = time.perf_counter()
            mean = model.encode(images)[0]
            times.append(time.perf_counter() - start)
    timed = sorted(times[2:])  # the first two batches warm up kernels and the allocator
    return {"ms_per_image": timed[len(timed) // 2] * 1e3 / batch, "latent": mean.tolist()}


def main() -> int:
    import numpy as np

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer batches, one round, no files")
    parser.add_argument("--batches", type=int, default=None, help="timed batches per variant (10)")
    parser.add_argument("--rounds", type=int, default=None, help="rounds over all variants (2)")
    parser.add_argument("--batch", type=int, default=24, help="images per batch")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    batches = args.batches or (3 if args.quick else 10)
    if args.worker:
        print(json.dumps(worker(json.loads(args.worker), batches, args.batch)))
        return 0
    rounds = args.rounds or (1 if args.quick else 2)
    best: dict[str, dict] = {}
    per_round: list[dict[str, float]] = []  # ms per image of every variant in each round
    for round_index in range(rounds):
        per_round.append({})
        for name, options in VARIANTS.items():
            result = run_variant(
                __file__,
                name,
                options,
                ["--batches", str(batches), "--batch", str(args.batch)],
                huge_pages=options["fast_allocator"],
                jemalloc=options["fast_allocator"],
            )
            if result is None:
                continue
            per_round[-1][name] = result["ms_per_image"]
            print(
                f"round {round_index + 1}/{rounds}  {name:52s} "
                f"{result['ms_per_image']:6.2f} ms/image"
            )
            if name not in best or result["ms_per_image"] < best[name]["ms_per_image"]:
                best[name] = result
    plain_name = next(iter(VARIANTS))
    plain = best[plain_name]
    command = command_line(__file__)
    lines = [
        "# Frozen image-encoder speed (CPU, fp32, one thread)",
        "",
        f"- date: {time.strftime('%Y-%m-%d')}",
        f"- machine: {machine()}",
        f"- command: `{command}`",
        f"- `image-vae-simple-k16`, posterior mean of {args.batch} SimpleRoom-v0 occupancy images "
        f"per batch; per variant the median of {batches} timed batches, best of {rounds} rounds "
        "over all variants, each variant in its own process. The machine may be shared: "
        "compare the rows of one run (the per-round ratios), not runs.",
        "",
        "| variant | ms per image | x faster than plain | in each round "
        "| largest latent difference |",
        "|---|---:|---:|---:|---:|",
    ]
    summary = {}
    for name, r in best.items():
        each = round_ratios(per_round, plain_name, name)  # times: plain / variant
        difference = float(np.max(np.abs(np.array(r["latent"]) - np.array(plain["latent"]))))
        speedup = plain["ms_per_image"] / r["ms_per_image"]
        lines.append(
            f"| {name} | {r['ms_per_image']:.2f} | {speedup:.2f} | {each} | {difference:.1e} |"
        )
        summary[name] = {
            "ms_per_image": r["ms_per_image"],
            "speedup": speedup,
            "latent_difference": difference,
        }
    publish(
        "\n".join(lines) + "\n",
        None if args.quick else ROOT / "results" / "image_encoding",
        command,
        batches=batches,
        rounds=rounds,
        batch=args.batch,
        results=summary,
        ms_per_image_per_round=per_round,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
