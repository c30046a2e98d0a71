"""Image-VAE training speed on the CPU: plain fp32 against the fast settings, side by side.

Usage::

    python speed/vae_training_speed.py            # writes results/vae_training_speed.{md,json}
    python speed/vae_training_speed.py --quick    # fewer steps, prints only

Each variant runs in its own process (allocator settings only take effect at start-up) and
trains the paper's image VAE (k = 16) on the same batches of SimpleRoom occupancy images, from
the same initialisation. Reported: images per second (best of the timed rounds), the ratio to
plain fp32 measured in the same run, and the loss after the same steps (to show that the fast
path does not change what is learned).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from _record import ROOT, command_line, machine, publish, round_ratios, run_variant

SETTINGS = ("thp", "channels_last", "bf16", "jemalloc", "lean_layers")
"""Each variant adds the next setting to the ones before it."""

VARIANT_NAMES = {
    "thp": "+ huge pages",
    "channels_last": "+ channels_last",
    "bf16": "+ bf16 autocast",
    "jemalloc": "+ jemalloc",
    "lean_layers": "+ lean layers (the lidar-nav default)",
}
VARIANTS = {"plain fp32": dict.fromkeys(SETTINGS, False)}
for index, setting in enumerate(SETTINGS):
    VARIANTS[VARIANT_NAMES[setting]] = {s: i <= index for i, s in enumerate(SETTINGS)}


def use_stock_layers(model) -> None:
    """Give the image VAE the paper's plain layers back: same weights, same function.

    Undoes the two "lean layer" choices of :class:`~lidar_nav_envs.models.ImageVAE`: the
    transposed convolutions compute their bias gradient inside again, and the first ReLU moves
    back before the max pooling.
    """
    from torch import nn

    from lidar_nav_envs.models.layers import ConvTranspose2dSummedBiasGrad

    for module in model.modules():
        if isinstance(module, ConvTranspose2dSummedBiasGrad):
            module.__class__ = nn.ConvTranspose2d
    layers = list(model.encoder)
    assert isinstance(layers[2], nn.MaxPool2d) and isinstance(layers[3], nn.ReLU)
    layers[2], layers[3] = layers[3], layers[2]
    model.encoder = nn.Sequential(*layers)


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
    if not options["lean_layers"]:
        use_stock_layers(model)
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
    parser.add_argument("--quick", action="store_true", help="fewer steps, one round, no files")
    parser.add_argument("--steps", type=int, default=None, help="timed steps per variant (24)")
    parser.add_argument("--rounds", type=int, default=None, help="rounds over all variants (2)")
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    steps = args.steps or (6 if args.quick else 24)
    if args.worker:
        print(json.dumps(worker(json.loads(args.worker), steps, args.batch, args.threads)))
        return 0
    rounds = args.rounds or (1 if args.quick else 2)
    results: dict[str, dict] = {}
    per_round: list[dict[str, float]] = []  # img/s of every variant in each round
    for round_index in range(rounds):
        per_round.append({})
        for name, options in VARIANTS.items():
            result = run_variant(
                __file__,
                name,
                options,
                ["--steps", str(steps), "--batch", str(args.batch), "--threads", str(args.threads)],
                huge_pages=options["thp"],
                jemalloc=options["jemalloc"],
            )
            if result is None:
                continue
            per_round[-1][name] = result["images_per_s"]
            print(
                f"round {round_index + 1}/{rounds}  {name:42s} {result['images_per_s']:6.1f} img/s"
                f"  loss after {steps} steps {result['final_loss']:.1f}",
                flush=True,
            )
            if name not in results or result["images_per_s"] > results[name]["images_per_s"]:
                results[name] = result
    base = results["plain fp32"]["images_per_s"]
    command = command_line(__file__)
    lines = [
        "# Image-VAE training speed (CPU)",
        "",
        f"- date: {time.strftime('%Y-%m-%d')}",
        f"- machine: {machine()}; torch threads: {args.threads}",
        f"- command: `{command}`",
        f"- batch {args.batch}; per variant the median of {steps} timed steps, best of {rounds} "
        "rounds over all variants; each variant in its own process, from the same "
        "initialisation on the same batches of SimpleRoom-v0 occupancy images",
        "- each row adds one setting to the row above; plain fp32 is the model with torch's "
        "stock layers, NCHW, float32, the default allocator",
        "",
        "| variant | img/s | x plain fp32 | x plain fp32 in each round | loss after the steps |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, r in results.items():
        each = round_ratios(per_round, name, "plain fp32")  # rates: variant / plain
        lines.append(
            f"| {name} | {r['images_per_s']:.1f} | {r['images_per_s'] / base:.2f} | {each} | "
            f"{r['final_loss']:.1f} |"
        )
    publish(
        "\n".join(lines) + "\n",
        None if args.quick else ROOT / "results" / "vae_training_speed",
        command,
        steps=steps,
        rounds=rounds,
        batch=args.batch,
        threads=args.threads,
        results=results,
        images_per_s_per_round=per_round,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
