"""``lidar-nav train-vae``, ``export-vae`` and ``sweep-vae``: train a VAE on a dataset, write a
run as a bundled model, and train, export and benchmark a grid of them."""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from lidar_nav_envs.cli._common import (
    NON_NEGATIVE,
    NON_NEGATIVE_NUMBER,
    POSITIVE,
    POSITIVE_NUMBER,
    add_fast_cpu_option,
    add_ray_address,
    existing_folder,
    precision,
    renamed,
    set_torch_threads,
)

COMMANDS: dict[str, tuple[str, str]] = {
    "train-vae": (
        "Train an occupancy-image VAE or a range VAE on a collected dataset (seeded and "
        "resumable; fp32 unless --precision bf16). Export the run with "
        "'lidar-nav export-vae'.",
        "lidar-nav train-vae --model range --dataset data/simple --run-dir runs/range-vae "
        "--latent-dim 16",
    ),
    "export-vae": (
        "Write a VAE training run as a bundled model: float16 safetensors weights and a JSON "
        "sidecar (architecture, data, budget, losses, sha256).",
        "lidar-nav export-vae --run-dir runs/range-vae --name my-range-vae-k16 --out pretrained",
    ),
    "sweep-vae": (
        "A grid of VAE trainings (latent sizes x betas): each point trains (resumable, in "
        "--storage), is exported and benchmarked; in parallel workers or on a Ray cluster. "
        "Writes a sweep table (sweep.md, sweep.json) and each point's benchmark.",
        "lidar-nav sweep-vae --dataset data/simple --out runs/sweep --model range "
        "--latent-dim 8,16 --beta 1,3",
    ),
}
"""Each command's description and example, as its ``--help`` shows them."""


# -- the training budget train-vae and sweep-vae share ----------------------------------------


def _add_vae_budget_arguments(parser: argparse.ArgumentParser) -> None:
    """The training flags ``train-vae`` and ``sweep-vae`` share (:func:`_vae_budget` reads them)."""
    parser.add_argument(
        "--epochs", type=POSITIVE, default=10, help="passes over the training split"
    )
    parser.add_argument(
        "--max-images", type=POSITIVE, help="stop after this many images (default: all epochs)"
    )
    parser.add_argument("--batch-size", type=POSITIVE, default=32, help="images per step")
    parser.add_argument("--lr", type=POSITIVE_NUMBER, default=1e-3, help="Adam's step size")
    parser.add_argument(
        "--precision",
        type=precision,
        default="fp32",
        metavar="{fp32,bf16}",
        help="fp32, or bf16 autocast: faster on CPUs with AMX or AVX512-BF16, 3-30x slower "
        "where torch emulates it, and another run than fp32 (default: fp32 on every machine)",
    )


def _vae_budget(args: argparse.Namespace) -> dict[str, Any]:
    """The :class:`~lidar_nav_envs.vae_training.TrainingConfig` fields of the shared flags."""
    return {
        "epochs": args.epochs,
        "max_images": args.max_images,
        "batch_size": args.batch_size,
        "learning_rate": args.lr,
        "precision": args.precision,
    }


# -- train-vae --------------------------------------------------------------------------------


def add_train_vae(commands) -> None:
    from lidar_nav_envs.vae_training import MODEL_KINDS, RENAMED_MODEL_KINDS

    train_vae = commands.add_parser("train-vae", help="train an image or range VAE")
    train_vae.add_argument(
        "--model",
        default="image",
        type=renamed("--model", RENAMED_MODEL_KINDS),
        choices=MODEL_KINDS,
        help="image: the occupancy-image VAE; range: the range VAE on the scan itself",
    )
    train_vae.add_argument(
        "--dataset", required=True, type=existing_folder, help="a folder made by lidar-nav collect"
    )
    train_vae.add_argument(
        "--run-dir", required=True, help="the run folder (new or empty, or the run to --resume)"
    )
    train_vae.add_argument("--latent-dim", type=POSITIVE, default=16, help="latent size k")
    train_vae.add_argument(
        "--beta", type=NON_NEGATIVE_NUMBER, default=1.0, help="KL weight (1: a plain VAE)"
    )
    _add_vae_budget_arguments(train_vae)
    train_vae.add_argument(
        "--seed", type=NON_NEGATIVE, default=0, help="initialisation, data order, latent noise"
    )
    train_vae.add_argument(
        "--threads", type=POSITIVE, help="torch threads (default: torch's choice)"
    )
    train_vae.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --run-dir (default: start a new run)",
    )
    train_vae.add_argument(
        "--init-from",
        help="start from these weights: a run folder, a model export-vae wrote (FOLDER/NAME) "
        "or a bundled model name (fine-tuning; default: a fresh initialisation)",
    )
    train_vae.add_argument(
        "--small-object-weight",
        type=float,
        default=1.0,
        help="weight of small obstacles' beams/pixels in the likelihood (1: the paper's ELBO)",
    )
    train_vae.add_argument(
        "--base-rate-bias",
        action="store_true",
        help="image VAE: start the output bias at the training images' mean occupancy "
        "(default: torch's initialisation, p = 0.5 per pixel)",
    )
    train_vae.add_argument(
        "--soft-target-px",
        type=float,
        default=0.0,
        help="image VAE: a distance-based soft target, exp(-d^2 / 2 sigma^2) at d pixels from "
        "the nearest occupied pixel, with this sigma in pixels (0: the paper's binary target)",
    )
    train_vae.add_argument(
        "--focal-gamma",
        type=float,
        default=0.0,
        help="image VAE: a focal factor (1 - p_t)^gamma on each pixel's likelihood term, so "
        "pixels already drawn well count less (0: the paper's ELBO)",
    )
    train_vae.add_argument(
        "--kl-warmup-images",
        type=NON_NEGATIVE,
        default=0,
        help="the KL weight rises linearly from 0 to --beta over this many training images "
        "(0: --beta from the start, the paper)",
    )
    train_vae.add_argument(
        "--coordinate-channels",
        action="store_true",
        help="image VAE: every convolution also sees the pixels' column and row as two "
        "channels, so the decoder can draw a small object where the latent says (default: "
        "the paper's layers)",
    )
    train_vae.add_argument(
        "--decoder-only",
        action="store_true",
        help="with --init-from: train the decoder alone, the encoder (and so the latent) kept "
        "as it is (default: train the whole VAE)",
    )
    train_vae.add_argument(
        "--snapshot-every",
        type=POSITIVE,
        help="keep the weights every this many images in <run-dir>/snapshots/ (default: none)",
    )
    add_fast_cpu_option(train_vae)
    train_vae.set_defaults(run=_train_vae)


def _train_vae(args: argparse.Namespace) -> int:
    from lidar_nav_envs.progress import bar_factory
    from lidar_nav_envs.stopping import stop_on_signals
    from lidar_nav_envs.vae_training import TrainingConfig, train_vae

    set_torch_threads(args.threads)
    config = TrainingConfig(
        model=args.model,
        latent_dim=args.latent_dim,
        beta=args.beta,
        seed=args.seed,
        **_vae_budget(args),
        init_from=args.init_from,
        small_object_weight=args.small_object_weight,
        base_rate_bias=args.base_rate_bias,
        soft_target_px=args.soft_target_px,
        focal_gamma=args.focal_gamma,
        kl_warmup_images=args.kl_warmup_images,
        coordinate_channels=args.coordinate_channels,
        decoder_only=args.decoder_only,
        snapshot_every_images=args.snapshot_every,
    )
    with stop_on_signals() as stop:
        result = train_vae(
            config,
            args.dataset,
            args.run_dir,
            resume=args.resume,
            progress=bar_factory(f"train {args.model} VAE", unit="batch"),
            stop=stop,
        )
    speed = (
        f"{result.images_per_second:.1f} images/s"
        if result.images_per_second > 0
        else "nothing left to train"
    )
    print(
        f"{result.images_seen} images seen, {result.epochs_done} epochs; final train loss "
        f"{result.final_train_loss:.1f}, validation loss {result.final_validation_loss:.1f} "
        f"(nats per scan); {speed}; run in {result.run_dir}"
    )
    return 0


# -- export-vae -------------------------------------------------------------------------------


MODEL_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


def _model_name(text: str) -> str:
    if not MODEL_NAME.fullmatch(text):
        raise argparse.ArgumentTypeError(
            f"a model name is letters, digits, '.', '_' and '-' (no path), got {text!r}"
        )
    return text


def add_export_vae(commands) -> None:
    export = commands.add_parser("export-vae", help="write a run as a bundled model")
    export.add_argument(
        "--run-dir", required=True, type=existing_folder, help="a run folder of lidar-nav train-vae"
    )
    export.add_argument(
        "--name", required=True, type=_model_name, help="the model's name, e.g. my-vae-k16"
    )
    export.add_argument(
        "--out", default="pretrained", help="folder for <name>.safetensors and <name>.json"
    )
    export.add_argument("--notes", default="", help="free text kept in the sidecar")
    export.add_argument(
        "--snapshot",
        type=POSITIVE,
        help="export the run's snapshot after this many images (train-vae --snapshot-every), "
        "scored on the run's validation scans (default: the run's checkpoint)",
    )
    add_fast_cpu_option(export)
    export.set_defaults(run=_export_vae)


def _export_vae(args: argparse.Namespace) -> int:
    from lidar_nav_envs.vae_training import export_pretrained

    path = export_pretrained(
        args.run_dir,
        args.name,
        args.out,
        command=args.command_line,
        notes=args.notes,
        snapshot=args.snapshot,
    )
    print(f"exported {args.name} to {path} and its weights beside it")
    return 0


# -- sweep-vae --------------------------------------------------------------------------------


def _comma_separated(convert: Callable[[str], Any]) -> Callable[[str], list[Any]]:
    def parse(text: str) -> list[Any]:
        words = [word.strip() for word in text.split(",")]
        if not all(words):
            raise argparse.ArgumentTypeError(f"expected comma-separated values, got {text!r}")
        return [convert(word) for word in words]

    return parse


def add_sweep_vae(commands) -> None:
    from lidar_nav_envs.vae_training import MODEL_KINDS

    sweep = commands.add_parser(
        "sweep-vae", help="train, export and benchmark a grid of VAEs (workers or Ray)"
    )
    sweep.add_argument(
        "--dataset", required=True, type=existing_folder, help="a folder made by lidar-nav collect"
    )
    sweep.add_argument(
        "--out", required=True, help="the sweep folder: sweep.md/json, points/ (resumed)"
    )
    sweep.add_argument("--model", default="image", choices=MODEL_KINDS, help="image or range VAE")
    sweep.add_argument(
        "--latent-dim",
        type=_comma_separated(POSITIVE),
        default="16",
        help="comma-separated latent sizes k",
    )
    sweep.add_argument(
        "--beta",
        type=_comma_separated(NON_NEGATIVE_NUMBER),
        default="1",
        help="comma-separated KL weights",
    )
    _add_vae_budget_arguments(sweep)
    sweep.add_argument(
        "--seed", type=NON_NEGATIVE, default=0, help="training and benchmark seed of every point"
    )
    sweep.add_argument(
        "--bench-max-scans",
        type=POSITIVE,
        default=4000,
        help="at most this many scans per split in each benchmark",
    )
    sweep.add_argument("--workers", type=POSITIVE, default=1, help="points trained at once")
    add_ray_address(sweep, "run one point per task on this Ray cluster")
    sweep.add_argument(
        "--storage",
        help="where runs, checkpoints and weights stay: a folder every node sees or an fsspec "
        "URL such as s3://bucket/sweep (default: <out>/storage)",
    )
    sweep.add_argument(
        "--threads",
        type=POSITIVE,
        help="torch threads per point (default: 1 with workers or Ray, else torch's choice)",
    )
    add_fast_cpu_option(sweep)
    sweep.set_defaults(run=_sweep_vae)


def _sweep_vae(args: argparse.Namespace) -> int:
    from lidar_nav_envs.vae_sweep import plan_sweep, run_sweep, sweep_markdown
    from lidar_nav_envs.vae_training import TrainingConfig

    base = TrainingConfig(model=args.model, seed=args.seed, **_vae_budget(args))
    parallel = args.workers > 1 or args.ray_address is not None
    points = plan_sweep(
        base,
        latent_dims=args.latent_dim,
        betas=args.beta,
        dataset=args.dataset,
        storage=args.storage or str(Path(args.out) / "storage"),
        bench_max_scans=args.bench_max_scans,
        threads=args.threads or (1 if parallel else None),
    )
    print(
        f"{len(points)} {args.model} VAEs (k {', '.join(map(str, args.latent_dim))} x beta "
        f"{', '.join(f'{b:g}' for b in args.beta)}); results in {args.out}",
        flush=True,
    )

    def report(row: dict) -> None:
        print(
            f"finished {row['name']}: validation -ELBO {row['validation_loss']:.1f} nats/scan, "
            f"MSE {row['mse']:.1f}",
            flush=True,
        )

    rows = run_sweep(
        points, args.out, workers=args.workers, ray_address=args.ray_address, on_result=report
    )
    print(sweep_markdown(rows))
    print(f"written: {Path(args.out) / 'sweep.md'}, {Path(args.out) / 'sweep.json'}")
    return 0
