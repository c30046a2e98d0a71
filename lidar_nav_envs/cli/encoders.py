"""``lidar-nav models``, ``bench-encoders`` and ``pole-curve``: describe the bundled encoders,
benchmark encoders on a dataset, and follow the pole metrics over a VAE's training."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from lidar_nav_envs.cli._common import (
    NON_NEGATIVE,
    POSITIVE,
    CliError,
    add_fast_cpu_option,
    bundled_name,
    existing_folder,
    set_torch_threads,
)

COMMANDS: dict[str, tuple[str, str]] = {
    "models": (
        "List the bundled encoders as a Markdown table: input, latent size, beta, training data, "
        "budget and validation loss.",
        "lidar-nav models range-vae-simple-k16 image-vae-simple-k16",
    ),
    "bench-encoders": (
        "Benchmark encoders on a dataset's test scans: reconstruction FP/FN/MSE with Welch "
        "tests, linear probes of the pole and obstacles, the pole metrics, the agent probes (the "
        "scripted oracle's action, the reward and the collision read from the latent, on a "
        "probe set of oracle episodes in the dataset's env) with each encoder's cost in "
        "CPU-seconds, and RL success from an experiment.",
        "lidar-nav bench-encoders --dataset data/simple --encoders image-vae-simple-k16,"
        "range-vae-simple-k16 --out results/encoders",
    ),
    "pole-curve": (
        "The pole metrics over a VAE's training: every weight snapshot of one or more train-vae "
        "runs (--snapshot-every) scored on a dataset with a pole; writes pole_curve.csv/.png.",
        "lidar-nav pole-curve --run-dir runs/range-vae --dataset data/simple --out results/pole",
    ),
}
"""Each command's description and example, as its ``--help`` shows them."""

PROBE_EPISODES = 1000
"""``--probe-episodes``' default: the library's
(:data:`lidar_nav_envs.encoder_eval.probe_set.DEFAULT_EPISODES`, tested equal), written here so
that building the parser imports no benchmark."""


# -- models -----------------------------------------------------------------------------------


def add_models(commands) -> None:
    models = commands.add_parser("models", help="list the bundled encoders (Markdown table)")
    models.add_argument(
        "names",
        nargs="*",
        type=bundled_name,
        metavar="NAME",
        help="only these bundled models (default: all)",
    )
    models.set_defaults(run=_models)


def _models(args: argparse.Namespace) -> int:
    from lidar_nav_envs.pretrained import list_models, metadata

    print(
        "| name | input | k | beta | trained on | images seen (full epochs) | validation -ELBO "
        "(nats/scan) |\n|---|---|---:|---:|---|---:|---:|"
    )
    for name in args.names or list_models():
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


# -- bench-encoders ---------------------------------------------------------------------------


def add_bench_encoders(commands) -> None:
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
        help="comma-separated encoder specs: bundled model names, package.module:attribute, "
        "models exported by export-vae (FOLDER/NAME), and/or the run folders of agents that "
        "trained their own encoder (--obs range-encoder/image-encoder: their actor's encoder, "
        "no decoder)",
    )
    bench.add_argument("--out", required=True, help="folder for results.md/csv/json and figures")
    bench.add_argument(
        "--max-scans", type=POSITIVE, help="at most this many scans per split (default: all)"
    )
    bench.add_argument(
        "--rl-results",
        type=existing_folder,
        help="an RL experiment folder (lidar-nav experiment) for the RL column (default: none)",
    )
    bench.add_argument(
        "--seed", type=NON_NEGATIVE, default=0, help="seed of samples, subsets and figures"
    )
    bench.add_argument("--batch-size", type=POSITIVE, default=64, help="scans per model call")
    bench.add_argument(
        "--no-agent-probes",
        action="store_true",
        help="skip the agent probes (expert action, reward, collision); their entries hold None "
        "(default: run them where the dataset comes from a simulated room)",
    )
    bench.add_argument(
        "--probe-episodes",
        type=POSITIVE,
        default=PROBE_EPISODES,
        help="oracle episodes of the agent probes' probe set, kept in --out as probe_set.npz "
        "and reused by a later run with the same settings",
    )
    bench.add_argument(
        "--verdict-only",
        action="store_true",
        help="compute only the encoder board's predicting metric and its agent verdict, in "
        "seconds per encoder; writes verdict.md/json into --out (default: the whole benchmark; "
        "--max-scans defaults to the board's)",
    )
    bench.add_argument("--threads", type=POSITIVE, help="torch threads (default: torch's choice)")
    bench.add_argument(
        "--record-in-sidecars",
        metavar="FOLDER",
        help="also write each bundled encoder's pole figures into its sidecar in FOLDER "
        "(e.g. pretrained) under 'pole_metrics' (default: don't)",
    )
    add_fast_cpu_option(bench)
    bench.set_defaults(run=_bench_encoders)


def _print_verdicts(results: dict) -> None:
    """The encoder board's verdict on each encoder, where it gives one."""
    from lidar_nav_envs.board import read_board, verdict_lines
    from lidar_nav_envs.board.verdict import row_verdict

    if results["board"].get("note"):  # results.md, printed above, says why there is none
        return
    board = read_board()
    print("\n".join(verdict_lines([row_verdict(row, board) for row in results["encoders"]], board)))


VERDICT_ONLY_EXCLUDES = ("rl_results", "no_agent_probes", "record_in_sidecars")
"""Options of the whole benchmark that ``--verdict-only`` does not take."""


def _bench_call(function: Any, args: argparse.Namespace, encoders: list[Any], **more: Any):
    """``function`` (the whole benchmark or the verdict alone) with the options both take."""
    from lidar_nav_envs.encoder_eval import resolve_dataset

    try:
        return function(
            resolve_dataset(args.dataset),
            encoders,
            args.out,
            max_scans=args.max_scans,
            seed=args.seed,
            batch_size=args.batch_size,
            command=args.command_line,
            probe_episodes=args.probe_episodes,
            **more,
        )
    except KeyError as error:  # an unknown bundled name: its message, without the quotes
        raise CliError(str(error.args[0]) if error.args else str(error)) from error


def _bench_verdict(args: argparse.Namespace, encoders: list[Any]) -> int:
    from lidar_nav_envs.board import read_board, verdict_lines
    from lidar_nav_envs.board.verdict import row_verdict
    from lidar_nav_envs.encoder_eval.verdict_only import bench_verdict

    given = [f"--{name.replace('_', '-')}" for name in VERDICT_ONLY_EXCLUDES if getattr(args, name)]
    if given:
        raise CliError(f"--verdict-only computes one metric and takes no {', '.join(given)}")
    results = _bench_call(bench_verdict, args, encoders)
    board = read_board()
    print("\n".join(verdict_lines([row_verdict(row, board) for row in results["encoders"]], board)))
    for row in results["encoders"]:
        print(f"  {row['name']}: {results['metric']} in {row['verdict_cpu_seconds']:.1f} CPU-s")
    print(
        f"  once for the dataset: {results['dataset_cpu_seconds']:.1f} CPU-s; written: "
        f"{results['files']['markdown']}, {results['files']['json']}"
    )
    return 0


def _bench_encoders(args: argparse.Namespace) -> int:
    from lidar_nav_envs.encoder_eval import bench_encoders, results_markdown

    set_torch_threads(args.threads)
    specs = [name.strip() for name in args.encoders.split(",") if name.strip()]
    encoders = [_agent_encoder_or_spec(spec) for spec in specs]
    if args.verdict_only:
        return _bench_verdict(args, encoders)
    results = _bench_call(
        bench_encoders,
        args,
        encoders,
        rl_results=args.rl_results,
        agent_probes=not args.no_agent_probes,
    )
    if args.record_in_sidecars:
        _record_pole_metrics(results, args.record_in_sidecars, args.command_line)
    print(results_markdown(results))
    if not args.no_agent_probes and results["agent_probes"] is None:
        print(f"note: {results['agent_probes_note']}")
    _print_verdicts(results)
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


def _agent_encoder_or_spec(spec: str) -> Any:
    """An agent's run folder becomes the encoder it trained; other encoder specs go on as given."""
    if not (Path(spec) / "config.json").is_file():
        return spec
    from lidar_nav_envs.rl import load_agent_encoder

    return load_agent_encoder(spec)


def _record_pole_metrics(results: dict, folder: str, command: str) -> None:
    """Write the bundled encoders' pole figures of a benchmark into their sidecars."""
    from lidar_nav_envs import pretrained

    bundled = set(pretrained.list_models())
    for entry in results["encoders"]:
        if entry["name"] not in bundled or not entry.get("pole_reconstruction"):
            continue
        figures = {
            "reconstruction": entry["pole_reconstruction"],
            "information": entry["pole_information"],
            "latent_activity": entry.get("latent_activity"),
            "dataset": results["dataset"],
            "command": command,
        }
        path = pretrained.record_metrics(entry["name"], "pole_metrics", figures, folder)
        print(f"pole figures of {entry['name']} written into {path}")


# -- pole-curve -------------------------------------------------------------------------------


def add_pole_curve(commands) -> None:
    curve = commands.add_parser("pole-curve", help="pole metrics over a VAE's training snapshots")
    curve.add_argument(
        "--run-dir",
        required=True,
        action="append",
        type=existing_folder,
        help="a train-vae run folder with snapshots (repeat to compare runs in one figure)",
    )
    curve.add_argument("--dataset", required=True, help="a dataset folder with a target pole")
    curve.add_argument("--out", required=True, help="folder for pole_curve.csv and .png")
    curve.add_argument(
        "--max-scans", type=POSITIVE, default=4000, help="at most this many scans per split"
    )
    curve.add_argument("--seed", type=NON_NEGATIVE, default=0, help="seed of subsets and probes")
    curve.add_argument("--threads", type=POSITIVE, help="torch threads (default: torch's choice)")
    add_fast_cpu_option(curve)
    curve.set_defaults(run=_pole_curve)


def _pole_curve(args: argparse.Namespace) -> int:
    from lidar_nav_envs.encoder_eval.pole_curve import pole_curve

    set_torch_threads(args.threads)
    rows = pole_curve(
        args.run_dir, args.dataset, args.out, max_scans=args.max_scans, seed=args.seed
    )
    for row in rows:
        print(
            f"{row['run']} after {row['images_seen']:,} images: sample near pole "
            f"{row['near_pole_fraction']:.2f} (chance {row['near_pole_chance']:.2f}), "
            f"MLP gain {row['mlp_gain']:+.2f}, ridge gain {row['ridge_gain']:+.2f}"
        )
    print(f"written: {args.out}/pole_curve.csv, {args.out}/pole_curve.png")
    return 0
