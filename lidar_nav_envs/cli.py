"""``lidar-nav``: thin command-line faces over the library (nothing imports this module)."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from lidar_nav_envs.io import write_gif


def _rollout(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import lidar_nav_envs  # noqa: F401  (registers the ids)
    from lidar_nav_envs.agents import make_reference_agent

    env = gym.make(args.env, backend=args.backend, render_mode="rgb_array")
    agent = make_reference_agent(args.agent, env)
    events: Counter[str] = Counter()
    frames: list[np.ndarray] = []
    for episode in range(args.episodes):
        obs, info = env.reset(seed=args.seed + episode)
        if hasattr(agent, "reset"):
            agent.reset(args.seed + episode)
        if episode == 0:
            frames.append(env.render())
        done = False
        steps = 0
        while not done:
            obs, _reward, terminated, truncated, info = env.step(agent(obs, env))
            steps += 1
            done = terminated or truncated
            if episode == 0:
                frames.append(env.render())
        outcome = info["event"] if terminated else "timeout"
        events[outcome] += 1
        print(
            f"episode {episode:3d}: {outcome:9s} after {steps:2d} targets "
            f"(room {env.unwrapped.world.size[0]:.1f} m x {env.unwrapped.world.size[1]:.1f} m)"
        )
    env.close()
    total = sum(events.values())
    print(
        f"\n{args.agent} agent on {args.env} ({args.backend}), {total} episodes: "
        + ", ".join(f"{k} {v / total:.0%}" for k, v in sorted(events.items()))
    )
    path = write_gif(Path(args.output), frames, fps=2)
    print(f"first episode rendered to {path}")
    return 0


def _progress_bar(description: str):
    """A tqdm progress bar factory ``(total, initial) -> bar``, or None without tqdm."""
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return lambda total, initial=0: tqdm(
        total=total, initial=initial, desc=description, dynamic_ncols=True
    )


def _collect(args: argparse.Namespace) -> int:
    from lidar_nav_envs.datasets import collect, preset, read_manifest

    overrides = {
        key: value
        for key, value in {
            "rooms": args.rooms,
            "trajectories_per_room": args.trajectories,
            "max_steps": args.max_steps,
            "seed": args.seed,
            "backend": args.backend,
        }.items()
        if value is not None
    }
    config = preset(args.preset, **overrides)
    bar_factory = _progress_bar(f"collect {args.preset}")

    def progress(results, total):
        if bar_factory is None:
            return results
        bar = bar_factory(total)

        def stream():
            try:
                for item in results:
                    bar.update(1)
                    yield item
            finally:
                bar.close()

        return stream()

    manifest_path = collect(config, args.out, workers=args.workers, progress=progress)
    manifest = read_manifest(args.out)
    print(
        f"{manifest['num_scans']} scans from {config.rooms} rooms in {args.out} "
        f"(splits by room: "
        + ", ".join(f"{k} {len(v)}" for k, v in manifest["splits"].items())
        + f"); {manifest_path}"
    )
    return 0


def _models(args: argparse.Namespace) -> int:
    from lidar_nav_envs.pretrained import list_models, metadata

    print(
        "| name | input | k | beta | trained on | images seen (full epochs) | validation -ELBO "
        "(nats/scan) |\n|---|---|---:|---:|---|---:|---:|"
    )
    for name in list_models():
        meta = metadata(name)
        data, training = meta["dataset"], meta["training"]
        source = data.get("source") or (
            f"{data.get('rooms')} rooms x {data.get('trajectories_per_room')} trajectories"
        )
        print(
            f"| `{name}` | {meta['input_kind']} | {meta['latent_dim']} | {meta['beta']:g} | "
            f"{data['env_id']}: {source}, {data['num_scans']:,} scans | "
            f"{training['images_seen']:,} ({training['epochs_completed'] or '<1'}) | "
            f"{meta['losses']['final_validation']:.0f} |"
        )
    return 0


def _import_scans(args: argparse.Namespace) -> int:
    """Read a recording and store it as a dataset; user errors are one line, exit 2."""
    from gymnasium.error import DependencyNotInstalled

    from lidar_nav_envs.datasets import DatasetError, import_recording, read_manifest
    from lidar_nav_envs.readers import ReaderError, load_killian, read_scans

    options = {
        name: value
        for name, value in (
            ("topic", args.topic),
            ("messages", args.message),
            ("max_range", args.sensor_max_range),
        )
        if value is not None
    }
    try:
        if args.source == "killian":
            if options:
                raise ValueError(
                    "killian: --topic, --message and --sensor-max-range do not apply "
                    "(Killian Court states its geometry and maximum range)"
                )
            recording = load_killian(on_error=args.on_error)
        else:
            recording = read_scans(args.source, on_error=args.on_error, **options)
        import_recording(
            recording,
            args.out,
            block_scans=args.block_scans,
            seed=args.seed,
            max_range=args.max_range,
        )
    except (ReaderError, DatasetError, ValueError, OSError, DependencyNotInstalled) as error:
        message = " ".join(str(error).split())
        print(f"lidar-nav import-scans: error: {message}", file=sys.stderr)
        return 2
    manifest = read_manifest(args.out)
    print(
        f"{manifest['num_scans']} scans of {recording.source} in {args.out}, "
        f"{manifest['collection']['rooms']} blocks of {args.block_scans} (splits: "
        + ", ".join(f"{k} {len(v)}" for k, v in manifest["splits"].items())
        + ")"
    )
    return 0


def _train_vae(args: argparse.Namespace) -> int:
    from lidar_nav_envs._runtime import enable_huge_pages, reexec_with_fast_allocator

    if not args.no_fast_cpu:
        reexec_with_fast_allocator("lidar_nav_envs.cli", sys.argv[1:])
        enable_huge_pages()
    import torch

    from lidar_nav_envs.vae_training import TrainingConfig, train_vae

    if args.threads:
        torch.set_num_threads(args.threads)
    config = TrainingConfig(
        model=args.model,
        latent_dim=args.latent,
        beta=args.beta,
        epochs=args.epochs,
        max_images=args.max_images,
        batch_size=args.batch_size,
        learning_rate=args.lr,
        seed=args.seed,
        precision=args.precision,
        init_from=args.init_from,
        small_object_weight=args.small_object_weight,
        snapshot_every_images=args.snapshot_every,
    )
    result = train_vae(
        config,
        args.data,
        args.run_dir,
        resume=args.resume,
        progress=_progress_bar(f"train {args.model} VAE"),
    )
    print(
        f"{result.images_seen} images seen, {result.epochs_done} epochs; final train loss "
        f"{result.final_train_loss:.1f}, validation loss {result.final_validation_loss:.1f} "
        f"(nats per scan); {result.images_per_second:.1f} images/s; run in {result.run_dir}"
    )
    return 0


def _export_vae(args: argparse.Namespace) -> int:
    from lidar_nav_envs.vae_training import export_pretrained

    command = "lidar-nav " + " ".join(sys.argv[1:])
    path = export_pretrained(args.run_dir, args.name, args.out, command=command, notes=args.notes)
    print(f"exported {args.name} to {path} and its weights beside it")
    return 0


def _same_run(run_dir: str, config) -> bool:
    """Whether ``run_dir`` holds a run with exactly ``config``."""
    import json
    from dataclasses import asdict

    path = Path(run_dir) / "config.json"
    if not path.exists():
        return False
    try:
        return json.loads(path.read_text()) == json.loads(json.dumps(asdict(config)))
    except (OSError, json.JSONDecodeError):
        return False


def _train(args: argparse.Namespace) -> int:
    from lidar_nav_envs._runtime import enable_huge_pages

    enable_huge_pages()
    import torch

    from lidar_nav_envs.rl import AgentConfig, summarize, train_agent

    if args.threads:
        torch.set_num_threads(args.threads)
    encoder = args.encoder if args.obs == "latent" else None
    config = AgentConfig(
        env_id=args.env,
        observation=args.obs,
        encoder=encoder,
        total_steps=args.steps,
        epoch_steps=args.epoch_steps,
        eval_episodes=args.eval_episodes,
        num_envs=args.envs,
        seed=args.seed,
        backend=args.backend,
        goal_in_observation=args.goal,
    )
    run_dir = args.run_dir or f"runs/td3-{args.env.split('-')[0].lower()}-{args.obs}-s{args.seed}"
    print(
        f"training TD3 on {args.env} with {args.obs} observations"
        + (f" from {encoder}" if encoder else "")
        + f" for {args.steps} steps "
        f"({args.envs} envs, evaluation every {args.epoch_steps} steps on "
        f"{args.eval_episodes} seeded episodes); run folder {run_dir}",
        flush=True,
    )
    resume = args.resume or _same_run(run_dir, config)
    if resume and not args.resume:
        print(f"{run_dir} holds this very run: resuming it (finished runs just report)")
    result = train_agent(config, run_dir, resume=resume)
    print(summarize(result))
    curve = result.run_dir / "learning_curve.png"
    if curve.exists():
        print(f"learning curve: {curve}")
    return 0


def _experiment(args: argparse.Namespace) -> int:
    from lidar_nav_envs.experiment import PAPER_SETUPS, run_experiment
    from lidar_nav_envs.rl import AgentConfig

    names = args.setups.split(",") if args.setups else list(PAPER_SETUPS)
    unknown = sorted(set(names) - set(PAPER_SETUPS))
    if unknown:
        raise SystemExit(f"unknown setup(s) {unknown}; choose from {sorted(PAPER_SETUPS)}")
    base = AgentConfig(
        env_id=args.env,
        total_steps=args.steps,
        epoch_steps=args.epoch_steps,
        eval_episodes=args.eval_episodes,
        num_envs=args.envs,
        goal_in_observation=args.goal,
    )
    seeds = list(range(args.seeds))
    print(
        f"{len(names)} setups x {len(seeds)} seeds, {args.steps} steps each, "
        f"{args.workers} workers; results in {args.out}",
        flush=True,
    )
    setups = {n: dict(PAPER_SETUPS[n]) for n in names}
    for item in args.setup_steps:
        setup, _, steps = item.partition("=")
        if setup not in setups or not steps.isdigit():
            raise SystemExit(
                f"--setup-steps takes SETUP=STEPS for one of {sorted(setups)}, got {item!r}"
            )
        setups[setup]["total_steps"] = int(steps)
    summary = run_experiment(
        args.out,
        setups=setups,
        seeds=seeds,
        base=base,
        workers=args.workers,
        ray_address=args.ray_address,
    )
    print((Path(args.out) / "summary.md").read_text())
    print(f"figure: {Path(args.out) / 'curves.png'}; {len(summary)} setups")
    return 0


def _bench_encoders(args: argparse.Namespace) -> int:
    from lidar_nav_envs.datasets import DatasetError
    from lidar_nav_envs.encoder_eval import (
        BenchmarkError,
        bench_encoders,
        resolve_dataset,
        results_markdown,
    )

    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    encoders = [name.strip() for name in args.encoders.split(",") if name.strip()]
    if not encoders:
        raise SystemExit("bench-encoders: --encoders names no encoder")
    try:
        results = bench_encoders(
            resolve_dataset(args.dataset),
            encoders,
            args.out,
            max_scans=args.max_scans,
            rl_results=args.rl_results,
            seed=args.seed,
            batch_size=args.batch_size,
            command=args.command_line,
        )
    except KeyError as error:
        raise SystemExit(f"bench-encoders: {error.args[0] if error.args else error}") from error
    except (DatasetError, BenchmarkError) as error:
        raise SystemExit(f"bench-encoders: {error}") from error
    print(results_markdown(results))
    files = results["files"]
    print(
        "written: "
        + ", ".join(str(files[key]) for key in ("markdown", "csv", "json") if key in files)
        + (
            f"; figures {files['reconstructions']}, {files['errors']}"
            if "errors" in files
            else f"; {files.get('figures_skipped', 'no figures')}"
        )
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lidar-nav", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    rollout = commands.add_parser(
        "rollout", help="play a reference agent's episodes, print their outcomes, render the first"
    )
    rollout.add_argument("--env", default="SimpleRoom-v0")
    rollout.add_argument("--backend", default="pybullet", choices=["pybullet", "analytic"])
    rollout.add_argument(
        "--agent",
        default="random",
        choices=["random", "pole-blind", "scripted-oracle"],
        help="a reference agent (lidar_nav_envs.agents)",
    )
    rollout.add_argument("--episodes", type=int, default=20)
    rollout.add_argument("--seed", type=int, default=0)
    rollout.add_argument("--output", default="outputs/rollout.gif")
    rollout.set_defaults(run=_rollout)

    collect = commands.add_parser(
        "collect", help="record a scan dataset by random driving (resumable, parallel)"
    )
    collect.add_argument("--preset", default="simple", choices=["simple", "cluttered"])
    collect.add_argument("--out", required=True, help="dataset folder (created or resumed)")
    collect.add_argument("--rooms", type=int)
    collect.add_argument("--trajectories", type=int, help="trajectories per room")
    collect.add_argument("--max-steps", type=int, help="scans per trajectory at most")
    collect.add_argument("--seed", type=int)
    collect.add_argument("--backend", choices=["analytic", "pybullet"])
    collect.add_argument("--workers", type=int, default=1)
    collect.set_defaults(run=_collect)

    models = commands.add_parser("models", help="list the bundled encoders (Markdown table)")
    models.set_defaults(run=_models)

    import_scans = commands.add_parser(
        "import-scans",
        help="store a real recording as a dataset (split by trajectory blocks)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    import_scans.add_argument(
        "--source",
        default="killian",
        help="'killian' (rtb-data) or a g2o / CARMEN log / ROS bag path",
    )
    import_scans.add_argument("--out", required=True, help="the dataset folder to write")
    import_scans.add_argument(
        "--block-scans", type=int, default=100, help="scans per block (a block is a 'room')"
    )
    import_scans.add_argument(
        "--max-range",
        type=float,
        default=10.0,
        help="metres; longer ranges become no return (at most 65.535: stored as uint16 mm)",
    )
    import_scans.add_argument("--seed", type=int, default=0, help="seeds the split of blocks")
    import_scans.add_argument(
        "--topic", help="ROS bags: the sensor_msgs/LaserScan topic (the reader's default: /scan)"
    )
    import_scans.add_argument(
        "--message",
        action="append",
        choices=["FLASER", "ROBOTLASER1"],
        help="CARMEN logs: read only this scan message (repeat for both; default: both)",
    )
    import_scans.add_argument(
        "--sensor-max-range",
        type=float,
        help="CARMEN FLASER: metres at and above which a range is the scanner's no-return "
        "code (default: the lowest of the log's top cluster of codes)",
    )
    import_scans.add_argument(
        "--on-error",
        choices=["raise", "skip"],
        default="raise",
        help="malformed lines or messages: fail naming the first, or skip and count them",
    )
    import_scans.set_defaults(run=_import_scans)

    train_vae = commands.add_parser("train-vae", help="train an image or raw-range VAE")
    train_vae.add_argument("--model", default="image", choices=["image", "raw"])
    train_vae.add_argument("--data", required=True, help="a folder made by lidar-nav collect")
    train_vae.add_argument("--run-dir", required=True)
    train_vae.add_argument("--latent", type=int, default=16)
    train_vae.add_argument("--beta", type=float, default=1.0)
    train_vae.add_argument("--epochs", type=int, default=10)
    train_vae.add_argument("--max-images", type=int)
    train_vae.add_argument("--batch-size", type=int, default=32)
    train_vae.add_argument("--lr", type=float, default=1e-3)
    train_vae.add_argument("--seed", type=int, default=0)
    train_vae.add_argument("--precision", default="bf16", choices=["bf16", "fp32"])
    train_vae.add_argument("--threads", type=int, help="torch threads (default: torch's choice)")
    train_vae.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    train_vae.add_argument(
        "--init-from",
        help="start from these weights: a bundled model name or a run folder (fine-tuning)",
    )
    train_vae.add_argument(
        "--small-object-weight",
        type=float,
        default=1.0,
        help="weight of small obstacles' beams/pixels in the likelihood (1: the paper's ELBO)",
    )
    train_vae.add_argument(
        "--snapshot-every",
        type=int,
        help="keep the weights every this many images in <run-dir>/snapshots/",
    )
    train_vae.add_argument(
        "--no-fast-cpu", action="store_true", help="no jemalloc restart and no huge pages"
    )
    train_vae.set_defaults(run=_train_vae)

    train = commands.add_parser("train", help="train a TD3 agent (the paper's RL setup)")
    train.add_argument("--env", default="SimpleRoom-v0")
    train.add_argument(
        "--obs", default="latent", choices=["latent", "raw", "image", "oracle", "ranges"]
    )
    train.add_argument(
        "--encoder",
        default="image-vae-simple-k16",
        help="bundled model name or module:attribute (with --obs latent)",
    )
    train.add_argument("--steps", type=int, default=30_000, help="environment steps")
    train.add_argument(
        "--epoch-steps", type=int, default=2_000, help="environment steps between evaluations"
    )
    train.add_argument("--eval-episodes", type=int, default=20)
    train.add_argument("--envs", type=int, default=4, help="vector envs")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--backend", default="analytic", choices=["analytic", "pybullet"])
    train.add_argument(
        "--goal",
        action="store_true",
        help="observe the pole's position (robot frame) beside the latent/scan",
    )
    train.add_argument("--threads", type=int, default=1, help="torch threads")
    train.add_argument("--run-dir")
    train.add_argument("--resume", action="store_true")
    train.set_defaults(run=_train)

    experiment = commands.add_parser(
        "experiment", help="the paper's RL experiment: setups x seeds, curves and summary"
    )
    experiment.add_argument("--out", default="runs/experiment")
    experiment.add_argument("--env", default="SimpleRoom-v0")
    experiment.add_argument("--setups", help="comma-separated subset of the paper's setups")
    experiment.add_argument("--seeds", type=int, default=3)
    experiment.add_argument("--steps", type=int, default=30_000)
    experiment.add_argument("--epoch-steps", type=int, default=2_000)
    experiment.add_argument("--eval-episodes", type=int, default=20)
    experiment.add_argument("--envs", type=int, default=4)
    experiment.add_argument("--workers", type=int, default=2)
    experiment.add_argument("--ray-address", help="run the seeds as tasks on this Ray cluster")
    experiment.add_argument(
        "--goal",
        action="store_true",
        help="every setup also observes the pole position (relative, metres) beside its input",
    )
    experiment.add_argument(
        "--setup-steps",
        action="append",
        default=[],
        metavar="SETUP=STEPS",
        help="another budget for one setup (repeatable)",
    )
    experiment.set_defaults(run=_experiment)

    bench = commands.add_parser(
        "bench-encoders",
        help="benchmark encoders on a dataset: FP/FN/MSE, Welch tests, linear probes, RL",
    )
    bench.add_argument(
        "--dataset",
        required=True,
        help="a dataset folder, or a preset name (simple, cluttered) meaning data/<name>",
    )
    bench.add_argument(
        "--encoders",
        required=True,
        help="comma-separated bundled model names and/or package.module:attribute",
    )
    bench.add_argument("--out", required=True, help="folder for results.md/csv/json and figures")
    bench.add_argument("--max-scans", type=int, help="at most this many scans per split")
    bench.add_argument("--rl-results", help="an RL experiment folder (lidar-nav experiment)")
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--batch-size", type=int, default=64, help="scans per model call")
    bench.add_argument("--threads", type=int, help="torch threads (default: torch's choice)")
    bench.set_defaults(run=_bench_encoders)

    export = commands.add_parser("export-vae", help="write a run as a bundled model")
    export.add_argument("--run-dir", required=True)
    export.add_argument("--name", required=True)
    export.add_argument("--out", default="pretrained")
    export.add_argument("--notes", default="")
    export.set_defaults(run=_export_vae)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.command_line = "lidar-nav " + shlex.join(argv)  # recorded by commands that report
    return int(args.run(args))


if __name__ == "__main__":
    sys.exit(main())
