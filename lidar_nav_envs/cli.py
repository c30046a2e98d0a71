"""``lidar-nav``: the command line of lidar-nav-envs (nothing imports this module).

Each subcommand is a thin face over one library function. User errors (unknown names, missing
or damaged files, bad values) end in one line on stderr and exit code 2; anything else is a bug
and ends in a traceback with a request to report it (exit code 1).
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import sys
import textwrap
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

import lidar_nav_envs
from lidar_nav_envs.io import write_gif
from lidar_nav_envs.stopping import Stopped

PROGRAM = "lidar-nav"
DESCRIPTION = (
    "lidar-nav: gymnasium environments for 2D-lidar robot navigation, after the paper 'The "
    "Pitfall of More Powerful Autoencoders in Lidar-Based Navigation'. Record scan datasets, "
    "train occupancy-image and range VAEs on them, train TD3 agents on the VAEs' latents (or "
    "end to end), run the paper's experiment and benchmark encoders."
)
EPILOG = """\
a session from scans to agents:
  lidar-nav rollout --agent scripted-oracle          # watch a reference agent
  lidar-nav collect --preset simple --out data/simple
  lidar-nav train-vae --model image --data data/simple --run-dir runs/image-vae
  lidar-nav train --obs latent --encoder image-vae-simple-k16
  lidar-nav experiment --seeds 3

'lidar-nav COMMAND --help' describes a command, its flags and their defaults."""

COMMANDS: dict[str, tuple[str, str]] = {
    "rollout": (
        "Play a reference agent (random, pole-blind or the scripted oracle) for some episodes, "
        "print every episode's outcome and render the first episode as a GIF.",
        "lidar-nav rollout --env ClutteredRoom-v0 --agent pole-blind --episodes 10",
    ),
    "collect": (
        "Record a scan dataset by random driving in generated rooms; the rooms are split into "
        "train, validation and test. Resumable (run it again on the same --out) and parallel "
        "(local workers, or one task per room on a Ray cluster).",
        "lidar-nav collect --preset cluttered --out data/cluttered --workers 2",
    ),
    "models": (
        "List the bundled encoders as a Markdown table: input, latent size, beta, training data, "
        "budget and validation loss.",
        "lidar-nav models range-vae-simple-k16 image-vae-simple-k16",
    ),
    "import-scans": (
        "Store a real lidar recording (the Killian Court log, a g2o or CARMEN log, a ROS bag) as "
        "a dataset, split by blocks of consecutive scans.",
        "lidar-nav import-scans --source killian --out data/real",
    ),
    "train-vae": (
        "Train an occupancy-image VAE or a range VAE on a collected dataset (seeded and "
        "resumable; bf16 where the CPU computes it natively, else fp32). Export the run with "
        "'lidar-nav export-vae'.",
        "lidar-nav train-vae --model range --data data/simple --run-dir runs/range-vae --latent 16",
    ),
    "export-vae": (
        "Write a VAE training run as a bundled model: float16 safetensors weights and a JSON "
        "sidecar (architecture, data, budget, losses, sha256).",
        "lidar-nav export-vae --run-dir runs/range-vae --name my-range-vae-k16 --out pretrained",
    ),
    "train": (
        "Train a TD3 agent (the paper's RL setup) on one observation: a frozen encoder's latent, "
        "an untrained encoder trained end to end, normalised ranges or the privileged oracle "
        "state; evaluated on seeded episodes after every epoch, beside the reference agents. "
        "Runs on the fast batched engine (stable-baselines3 with --engine sb3).",
        "lidar-nav train --obs latent --encoder range-vae-simple-k16 --steps 30000 --seed 1",
    ),
    "experiment": (
        "The paper's RL experiment: setups x seeds, each seed with its own run folder "
        "(resumable; the fast engine trains a setup's seeds together), in parallel workers or on "
        "a Ray cluster; writes curves, a figure and a summary.",
        "lidar-nav experiment --setups range-vae,image-vae --seeds 3 --out runs/experiment",
    ),
    "bench-encoders": (
        "Benchmark encoders on a dataset's test scans: reconstruction FP/FN/MSE with Welch "
        "tests, linear probes of the pole and obstacles, and RL success from an experiment.",
        "lidar-nav bench-encoders --dataset data/simple --encoders image-vae-simple-k16,"
        "range-vae-simple-k16 --out results/encoders",
    ),
    "sweep-vae": (
        "A grid of VAE trainings (latent sizes x betas): each point trains (resumable, in "
        "--storage), is exported and benchmarked; in parallel workers or on a Ray cluster. "
        "Writes a sweep table (sweep.md, sweep.json) and each point's benchmark.",
        "lidar-nav sweep-vae --data data/simple --out runs/sweep --model range --latent 8,16 "
        "--beta 1,3",
    ),
    "pole-curve": (
        "The pole metrics over a VAE's training: every weight snapshot of one or more train-vae "
        "runs (--snapshot-every) scored on a dataset with a pole; writes pole_curve.csv/.png.",
        "lidar-nav pole-curve --run-dir runs/range-vae --dataset data/simple --out results/pole",
    ),
}
"""Each command's description and example, as its ``--help`` shows them."""


class CliError(Exception):
    """A user error a command found: printed as one line, exit code 2."""


USER_ERRORS: tuple[type[BaseException], ...] = (
    CliError,
    ValueError,  # the library's bad-input errors (configs, run folders, datasets, weights)
    OSError,  # missing, unreadable or unwritable files
    ImportError,  # an optional dependency that is not installed (the message says which)
    FloatingPointError,  # a training run that diverged (the message says what to change)
)
"""What a command raises for bad input or a bad environment, rather than for a bug."""


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line on stderr (exit code 2)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help with every flag's default shown (flags without one say in words what happens)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or not action.option_strings
            or default is None
            or default is False
            or default == []
            or default is argparse.SUPPRESS
        ):
            return text
        return f"{text} (default: %(default)s)"


def _one_line(error: BaseException) -> str:
    """The error's message on one line."""
    if isinstance(error, OSError) and error.strerror and error.filename:
        message = f"{error.strerror}: {error.filename}"
    else:
        message = str(error) or type(error).__name__
    return " ".join(message.split())


# -- argument types: a bad value is a one-line usage error ------------------------------------


def _integer(low: int) -> Callable[[str], int]:
    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {text!r}")
        return value

    convert.__name__ = f"integer >= {low}"
    return convert


def _number(low: float, *, inclusive: bool) -> Callable[[str], float]:
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (value >= low if inclusive else value > low) or value == float("inf"):
            bound = f">= {low:g}" if inclusive else f"> {low:g}"
            raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {text!r}")
        return value

    convert.__name__ = "number"
    return convert


POSITIVE = _integer(1)
NON_NEGATIVE = _integer(0)
POSITIVE_NUMBER = _number(0.0, inclusive=False)
NON_NEGATIVE_NUMBER = _number(0.0, inclusive=True)


def _renamed(flag: str, renames: dict[str, str]) -> Callable[[str], str]:
    """A type that refuses an old value of ``flag`` (one used before 0.1.0), naming the new one."""

    def convert(text: str) -> str:
        if text in renames:
            raise argparse.ArgumentTypeError(f"{text} is now called {renames[text]}; use that name")
        return text

    convert.__name__ = flag
    return convert


def _device(text: str) -> str:
    if not re.fullmatch(r"auto|cpu|mps|(cuda|xpu)(:\d+)?", text):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a torch device; use auto, cpu, cuda or cuda:N"
        )
    return text


def _usable_device(device: str) -> str:
    """``device`` where torch can use it (a one-line error where it cannot)."""
    from lidar_nav_envs._runtime import resolve_device

    resolved = resolve_device(device)
    if resolved.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise CliError(f"--device {device}: torch sees no CUDA GPU here; use cpu or auto")
    return resolved


def _env_id(text: str) -> str:
    from lidar_nav_envs.registration import ENV_IDS

    if text not in ENV_IDS:
        raise argparse.ArgumentTypeError(
            f"unknown env id {text!r}; choose one of {', '.join(ENV_IDS)}"
        )
    return text


def _bundled_name(text: str) -> str:
    """A bundled model's name (an old name is refused with the new one)."""
    from lidar_nav_envs.pretrained import RENAMED_MODELS, list_models

    if text in RENAMED_MODELS:
        raise argparse.ArgumentTypeError(f"{text} is now called {RENAMED_MODELS[text]}")
    if text not in list_models():
        raise argparse.ArgumentTypeError(
            f"unknown bundled model {text!r}; bundled: {', '.join(list_models())} "
            "('lidar-nav models' describes them)"
        )
    return text


def _encoder(text: str) -> str:
    """A bundled model's name or ``package.module:attribute`` (imported when training starts)."""
    if ":" in text:
        module, _, attribute = text.partition(":")
        if not module or not attribute:
            raise argparse.ArgumentTypeError(
                f"expected package.module:attribute or a bundled name, got {text!r}"
            )
        return text
    return _bundled_name(text)


def _folder(text: str) -> str:
    """An existing folder."""
    if not Path(text).is_dir():
        what = "is not a folder" if Path(text).exists() else "does not exist"
        raise argparse.ArgumentTypeError(f"{text} {what}")
    return text


MODEL_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


def _model_name(text: str) -> str:
    if not MODEL_NAME.fullmatch(text):
        raise argparse.ArgumentTypeError(
            f"a model name is letters, digits, '.', '_' and '-' (no path), got {text!r}"
        )
    return text


def _setup_names(text: str) -> list[str]:
    """Comma-separated setup names of the paper's experiment (old names with a notice)."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise argparse.ArgumentTypeError("names no setup")
    return [_setup(name) for name in names]


def _setup(name: str) -> str:
    from lidar_nav_envs.experiment import RENAMED_SETUPS, SETUPS

    if name in RENAMED_SETUPS:
        raise argparse.ArgumentTypeError(f"the setup {name} is now called {RENAMED_SETUPS[name]}")
    if name not in SETUPS:
        raise argparse.ArgumentTypeError(f"unknown setup {name!r}; choose from {', '.join(SETUPS)}")
    return name


def _setup_steps(text: str) -> tuple[str, int]:
    setup, _, steps = text.partition("=")
    if not steps.isdigit() or int(steps) < 1:
        raise argparse.ArgumentTypeError(f"expected SETUP=STEPS (STEPS >= 1), got {text!r}")
    return _setup(setup), int(steps)


def _portable(argv: Iterable[str]) -> list[str]:
    """``argv`` with absolute paths made relative to the working folder (for records)."""

    def relative(word: str) -> str:
        flag, equals, value = word.partition("=") if word.startswith("--") else ("", "", word)
        if os.path.isabs(value):
            value = os.path.relpath(value)
        return f"{flag}{equals}{value}"

    return [relative(word) for word in argv]


def _set_torch_threads(threads: int | None) -> None:
    if threads:
        import torch

        torch.set_num_threads(threads)


# -- commands ---------------------------------------------------------------------------------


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


def _tracked(items: Iterable[Any], bar) -> Iterator[Any]:
    """``items``, advancing ``bar`` by one per item; the bar is closed at the end."""
    try:
        for item in items:
            bar.update(1)
            yield item
    finally:
        bar.close()


def _collect(args: argparse.Namespace) -> int:
    from lidar_nav_envs.datasets import collect, preset, read_manifest
    from lidar_nav_envs.progress import progress_bar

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

    def progress(results, total):
        bar = progress_bar(total, description=f"collect {args.preset}", unit="room")
        return results if bar is None else _tracked(results, bar)

    manifest_path = collect(
        config, args.out, workers=args.workers, ray_address=args.ray_address, progress=progress
    )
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


def _import_scans(args: argparse.Namespace) -> int:
    """Read a recording, store it as a dataset and print the import's summary; user errors are
    one line (an unknown format's with an example after it), exit 2."""
    import warnings

    from gymnasium.error import DependencyNotInstalled

    from lidar_nav_envs.datasets import DatasetError, describe_import, import_recording
    from lidar_nav_envs.readers import (
        ReaderError,
        ReaderWarning,
        UnknownFormatError,
        load_killian,
        read_scans,
    )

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
        with warnings.catch_warnings():  # what they say is in the summary
            warnings.simplefilter("ignore", ReaderWarning)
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
        problem, example = str(error), ""
        if isinstance(error, UnknownFormatError):  # one line, then the example
            problem, _, example = problem.partition("\n")
        print(f"lidar-nav import-scans: error: {' '.join(problem.split())}", file=sys.stderr)
        if example:
            print(example.rstrip("\n"), file=sys.stderr)
        return 2
    print(describe_import(args.out))
    return 0


def _train_vae(args: argparse.Namespace) -> int:
    from lidar_nav_envs.progress import bar_factory
    from lidar_nav_envs.stopping import stop_on_signals
    from lidar_nav_envs.vae_training import TrainingConfig, train_vae

    _set_torch_threads(args.threads)
    config = TrainingConfig(
        model=args.model,
        latent_dim=args.latent,
        beta=args.beta,
        seed=args.seed,
        **_vae_budget(args),
        init_from=args.init_from,
        small_object_weight=args.small_object_weight,
        base_rate_bias=args.base_rate_bias,
        soft_target_px=args.soft_target_px,
        snapshot_every_images=args.snapshot_every,
    )
    with stop_on_signals() as stop:
        result = train_vae(
            config,
            args.data,
            args.run_dir,
            resume=args.resume,
            progress=bar_factory(f"train {args.model} VAE", unit="batch"),
            stop=stop,
        )
    print(
        f"{result.images_seen} images seen, {result.epochs_done} epochs; final train loss "
        f"{result.final_train_loss:.1f}, validation loss {result.final_validation_loss:.1f} "
        f"(nats per scan); {result.images_per_second:.1f} images/s; run in {result.run_dir}"
    )
    return 0


def _export_vae(args: argparse.Namespace) -> int:
    from lidar_nav_envs.vae_training import export_pretrained

    path = export_pretrained(
        args.run_dir, args.name, args.out, command=args.command_line, notes=args.notes
    )
    print(f"exported {args.name} to {path} and its weights beside it")
    return 0


def _agent_config(args: argparse.Namespace, **fields: Any):
    """The :class:`~lidar_nav_envs.rl.AgentConfig` of the shared agent flags, plus ``fields``."""
    from lidar_nav_envs.rl import AgentConfig

    return AgentConfig(
        env_id=args.env,
        total_steps=args.steps,
        epoch_steps=args.epoch_steps,
        eval_episodes=args.eval_episodes,
        num_envs=args.envs,
        batch_size=args.batch_size,
        gradient_steps=args.gradient_steps,
        goal_in_observation=args.goal,
        target_in_scan=not args.hide_target,
        engine=args.engine,
        **fields,
    )


def _engine_words(config) -> str:
    """``fast engine, 8 envs, batch 128, update-to-data ratio 0.5``."""
    engine = "fast engine" if config.engine == "fast" else "stable-baselines3"
    return (
        f"{engine}, {config.num_envs} envs, batch {config.batch_size}, update-to-data ratio "
        f"{config.utd_ratio:g}"
    )


def _train(args: argparse.Namespace) -> int:
    from lidar_nav_envs.rl import holds_this_run, summarize, train_agent

    _set_torch_threads(args.threads)
    encoder = args.encoder if args.obs == "latent" else None
    config = _agent_config(
        args, observation=args.obs, encoder=encoder, seed=args.seed, backend=args.backend
    )
    run_dir = args.run_dir or f"runs/td3-{args.env.split('-')[0].lower()}-{args.obs}-s{args.seed}"
    print(
        f"training TD3 ({_engine_words(config)}) on {args.env} with {args.obs} observations"
        + (f" from {encoder}" if encoder else "")
        + f" for {args.steps} steps (evaluation every {args.epoch_steps} steps on "
        f"{args.eval_episodes} seeded episodes); run folder {run_dir}",
        flush=True,
    )
    resume = args.resume or holds_this_run(config, run_dir)
    if resume and not args.resume:
        print(f"{run_dir} holds this very run: resuming it (finished runs just report)")
    result = train_agent(
        config,
        run_dir,
        resume=resume,
        device=_usable_device(args.device),
        trust_pickle=args.trust_pickle,
    )
    print(summarize(result))
    curve = result.run_dir / "learning_curve.png"
    if curve.exists():
        print(f"learning curve: {curve}")
    return 0


def _plural(count: int, noun: str) -> str:
    return f"{count} {noun}" + ("" if count == 1 else "s")


def _print_task_result(summary: dict) -> None:
    """One line per finished experiment task: its setup, seeds and final success rates."""
    finals = ", ".join(
        f"seed {seed} {rate:.2f}"
        for seed, rate in zip(summary["seeds"], summary["final_success_rates"], strict=True)
    )
    print(f"finished {summary['setup']}: final success {finals}", flush=True)


def _experiment(args: argparse.Namespace) -> int:
    from lidar_nav_envs.experiment import PAPER_SETUPS, SETUPS, run_experiment

    names = args.setups or list(PAPER_SETUPS)
    setups = {name: dict(SETUPS[name]) for name in names}
    for setup, steps in args.setup_steps:
        if setup not in setups:
            raise CliError(
                f"--setup-steps names {setup!r}, which is not among the chosen setups "
                f"({', '.join(setups)}); add it to --setups"
            )
        setups[setup]["total_steps"] = steps
    if args.gpus_per_task is not None and not args.ray_address:
        raise CliError(
            "--gpus-per-task is what each Ray task asks for: give it with --ray-address "
            "(on this machine every task sees its GPUs; choose one with --device)"
        )
    base = _agent_config(args)
    seeds = list(range(args.seeds))
    budgets = {name: setups[name].get("total_steps", args.steps) for name in names}
    steps = (
        f"{args.steps} steps each"
        if len(set(budgets.values())) == 1
        else "steps " + ", ".join(f"{name} {budget}" for name, budget in budgets.items())
    )
    where = "on Ray" if args.ray_address else _plural(args.workers, "worker")
    print(
        f"{_plural(len(names), 'setup')} x {_plural(len(seeds), 'seed')}, {steps}, {where}; "
        f"results in {args.out}",
        flush=True,
    )
    summary = run_experiment(
        args.out,
        setups=setups,
        seeds=seeds,
        base=base,
        workers=args.workers,
        ray_address=args.ray_address,
        storage=args.storage,
        # On Ray the tasks' nodes, not this one, must have the GPU.
        device=args.device if args.ray_address else _usable_device(args.device),
        gpus_per_task=args.gpus_per_task,
        on_result=_print_task_result,
        trust_pickle=args.trust_pickle,
    )
    print((Path(args.out) / "summary.md").read_text())
    print(f"figure: {Path(args.out) / 'curves.png'}; {len(summary)} setups")
    return 0


def _sweep_vae(args: argparse.Namespace) -> int:
    from lidar_nav_envs.vae_sweep import plan_sweep, run_sweep, sweep_markdown
    from lidar_nav_envs.vae_training import TrainingConfig

    base = TrainingConfig(model=args.model, seed=args.seed, **_vae_budget(args))
    parallel = args.workers > 1 or args.ray_address is not None
    points = plan_sweep(
        base,
        latent_dims=args.latent,
        betas=args.beta,
        dataset=args.data,
        storage=args.storage or str(Path(args.out) / "storage"),
        bench_max_scans=args.bench_max_scans,
        threads=args.threads or (1 if parallel else None),
    )
    print(
        f"{len(points)} {args.model} VAEs (k {', '.join(map(str, args.latent))} x beta "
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


def _pole_curve(args: argparse.Namespace) -> int:
    from lidar_nav_envs.datasets import DatasetError
    from lidar_nav_envs.encoder_eval import BenchmarkError
    from lidar_nav_envs.encoder_eval.pole_curve import pole_curve

    _set_torch_threads(args.threads)
    try:
        rows = pole_curve(
            args.run_dir, args.dataset, args.out, max_scans=args.max_scans, seed=args.seed
        )
    except (DatasetError, BenchmarkError) as error:
        raise CliError(str(error)) from error
    for row in rows:
        print(
            f"{row['run']} after {row['images_seen']:,} images: sample near pole "
            f"{row['near_pole_fraction']:.2f} (chance {row['near_pole_chance']:.2f}), "
            f"MLP gain {row['mlp_gain']:+.2f}, ridge gain {row['ridge_gain']:+.2f}"
        )
    print(f"written: {args.out}/pole_curve.csv, {args.out}/pole_curve.png")
    return 0


def _agent_encoder_or_spec(spec: str) -> Any:
    """An agent's run folder becomes the encoder it trained; other encoder specs go on as given."""
    if not (Path(spec) / "config.json").is_file():
        return spec
    from lidar_nav_envs.rl import load_agent_encoder

    return load_agent_encoder(spec)


def _bench_encoders(args: argparse.Namespace) -> int:
    from lidar_nav_envs.datasets import DatasetError
    from lidar_nav_envs.encoder_eval import (
        BenchmarkError,
        bench_encoders,
        resolve_dataset,
        results_markdown,
    )

    _set_torch_threads(args.threads)
    specs = [name.strip() for name in args.encoders.split(",") if name.strip()]
    if not specs:
        raise CliError(
            "--encoders names no encoder: give bundled names or package.module:attribute"
        )
    encoders = [_agent_encoder_or_spec(spec) for spec in specs]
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
        raise CliError(str(error.args[0]) if error.args else str(error)) from error
    except (DatasetError, BenchmarkError) as error:
        raise CliError(str(error)) from error
    if args.record_in_sidecars:
        _record_pole_metrics(results, args.record_in_sidecars, args.command_line)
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


def _add_agent_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags ``train`` and ``experiment`` share (one :func:`_agent_config` reads them)."""
    from lidar_nav_envs.rl import ENGINES, AgentConfig

    parser.add_argument(
        "--env", type=_env_id, default="SimpleRoom-v0", help="the env id to train in"
    )
    parser.add_argument(
        "--steps", type=POSITIVE, default=30_000, help="environment steps per training run"
    )
    parser.add_argument(
        "--epoch-steps",
        type=POSITIVE,
        default=2_000,
        help="environment steps between evaluations (summed over the vector envs)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=POSITIVE,
        default=20,
        help="seeded evaluation episodes after every epoch",
    )
    defaults = AgentConfig()
    parser.add_argument(
        "--engine",
        choices=ENGINES,
        help="fast: the batched TD3 engine (lidar_nav_envs.td3); sb3: stable-baselines3's TD3 "
        "(default: fast, except for the end-to-end encoders --obs range-encoder/image-encoder, "
        "which only sb3 trains)",
    )
    parser.add_argument(
        "--envs",
        type=POSITIVE,
        default=defaults.num_envs,
        help="vector envs stepped (and encoded) together",
    )
    parser.add_argument(
        "--batch-size", type=POSITIVE, default=defaults.batch_size, help="TD3's minibatch"
    )
    parser.add_argument(
        "--gradient-steps",
        type=NON_NEGATIVE,
        default=defaults.gradient_steps,
        help="gradient updates per vector step; the update-to-data ratio is this / --envs",
    )
    parser.add_argument(
        "--device",
        type=_device,
        default="auto",
        help="torch device of the networks: auto (a GPU where torch sees one), cpu, cuda",
    )
    parser.add_argument(
        "--goal",
        action="store_true",
        help="also observe the pole's position (robot frame, metres) beside the input: a "
        "deviation from the paper (default: the input alone, as in the paper)",
    )
    parser.add_argument(
        "--hide-target",
        action="store_true",
        help="leave the target pole out of every scan (still rewarded): the learned "
        "pole-blind control (default: the lidar sees it)",
    )


def _add_rollout(commands) -> None:
    rollout = commands.add_parser(
        "rollout", help="play a reference agent's episodes, print their outcomes, render the first"
    )
    rollout.add_argument("--env", type=_env_id, default="SimpleRoom-v0", help="the env id")
    rollout.add_argument(
        "--backend", default="pybullet", choices=["pybullet", "analytic"], help="lidar backend"
    )
    rollout.add_argument(
        "--agent",
        default="random",
        choices=["random", "pole-blind", "scripted-oracle"],
        help="a reference agent (lidar_nav_envs.agents)",
    )
    rollout.add_argument("--episodes", type=POSITIVE, default=20, help="episodes to play")
    rollout.add_argument(
        "--seed", type=NON_NEGATIVE, default=0, help="episode i is reset with seed + i"
    )
    rollout.add_argument(
        "--output", default="outputs/rollout.gif", help="the GIF of the first episode"
    )
    rollout.set_defaults(run=_rollout)


def _add_collect(commands) -> None:
    collect = commands.add_parser(
        "collect", help="record a scan dataset by random driving (resumable, parallel)"
    )
    collect.add_argument(
        "--preset", default="simple", choices=["simple", "cluttered"], help="room generator"
    )
    collect.add_argument("--out", required=True, help="dataset folder (created or resumed)")
    collect.add_argument("--rooms", type=POSITIVE, help="rooms to generate (default: the preset's)")
    collect.add_argument(
        "--trajectories", type=POSITIVE, help="trajectories per room (default: the preset's)"
    )
    collect.add_argument(
        "--max-steps", type=POSITIVE, help="scans per trajectory at most (default: the preset's)"
    )
    collect.add_argument(
        "--seed", type=NON_NEGATIVE, help="seed of rooms, walks and splits (default: the preset's)"
    )
    collect.add_argument(
        "--backend", choices=["analytic", "pybullet"], help="lidar backend (default: the preset's)"
    )
    collect.add_argument("--workers", type=POSITIVE, default=1, help="parallel processes")
    _add_ray_address(collect, "collect one room per task on this Ray cluster")
    collect.set_defaults(run=_collect)


def _add_ray_address(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--ray-address",
        metavar="ADDRESS",
        help=f"{what} ('auto': the cluster started on this machine with 'ray start'; "
        "default: on this machine, --workers processes)",
    )


def _add_models(commands) -> None:
    models = commands.add_parser("models", help="list the bundled encoders (Markdown table)")
    models.add_argument(
        "names",
        nargs="*",
        type=_bundled_name,
        metavar="NAME",
        help="only these bundled models (default: all)",
    )
    models.set_defaults(run=_models)


def _stored_max_range(text: str) -> float:
    """``import-scans --max-range``: metres, positive and at most what a dataset stores."""
    from lidar_nav_envs.datasets import MAX_STORED_RANGE

    value = POSITIVE_NUMBER(text)
    if value > MAX_STORED_RANGE:
        raise argparse.ArgumentTypeError(
            f"expected at most {MAX_STORED_RANGE:g} (metres: datasets store ranges as uint16 "
            f"millimetres), got {text!r}"
        )
    return value


def _add_import_scans(commands) -> None:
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
        "--block-scans", type=POSITIVE, default=100, help="scans per block (a block is a 'room')"
    )
    import_scans.add_argument(
        "--max-range",
        type=_stored_max_range,
        default=10.0,
        help="metres; longer ranges become no return (at most 65.535: stored as uint16 mm)",
    )
    import_scans.add_argument(
        "--seed", type=NON_NEGATIVE, default=0, help="seeds the split of blocks"
    )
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
        type=POSITIVE_NUMBER,
        help="CARMEN FLASER: metres at and above which a range is the scanner's no-return "
        "code (default: found from the log's codes, see the summary)",
    )
    import_scans.add_argument(
        "--on-error",
        choices=["raise", "skip"],
        default="raise",
        help="malformed lines or messages: fail naming the first, or skip them (the summary "
        "counts them by kind)",
    )
    import_scans.set_defaults(run=_import_scans)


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
        default="auto",
        choices=["auto", "bf16", "fp32"],
        help="auto: bf16 autocast where the CPU has it natively (AMX, AVX512-BF16), else fp32 "
        "(emulated bf16 is 3-30x slower)",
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


def _add_fast_cpu_option(parser: argparse.ArgumentParser) -> None:
    """``--no-fast-cpu`` for a command that runs torch: by default the ``lidar-nav`` process
    restarts itself once with jemalloc and asks torch for huge pages (``_runtime``; measured in
    ``speed/image_encoding.py`` and ``speed/vae_training_speed.py``); a call of :func:`main`
    with its own ``argv`` never restarts its process."""
    parser.add_argument(
        "--no-fast-cpu",
        action="store_true",
        help="no jemalloc restart and no huge pages (default: both where available)",
    )
    parser.set_defaults(fast_cpu=True)


def _add_train_vae(commands) -> None:
    from lidar_nav_envs.vae_training import MODEL_KINDS, RENAMED_MODEL_KINDS

    train_vae = commands.add_parser("train-vae", help="train an image or range VAE")
    train_vae.add_argument(
        "--model",
        default="image",
        type=_renamed("--model", RENAMED_MODEL_KINDS),
        choices=MODEL_KINDS,
        help="image: the occupancy-image VAE; range: the range VAE on the scan itself",
    )
    train_vae.add_argument(
        "--data", required=True, type=_folder, help="a folder made by lidar-nav collect"
    )
    train_vae.add_argument(
        "--run-dir", required=True, help="the run folder (new or empty, or the run to --resume)"
    )
    train_vae.add_argument("--latent", type=POSITIVE, default=16, help="latent size k")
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
        help="start from these weights: a bundled model name or a run folder (fine-tuning; "
        "default: a fresh initialisation)",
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
        "--snapshot-every",
        type=POSITIVE,
        help="keep the weights every this many images in <run-dir>/snapshots/ (default: none)",
    )
    _add_fast_cpu_option(train_vae)
    train_vae.set_defaults(run=_train_vae)


def _add_train(commands) -> None:
    from lidar_nav_envs.rl import OBSERVATIONS, RENAMED_OBSERVATIONS

    train = commands.add_parser("train", help="train a TD3 agent (the paper's RL setup)")
    _add_agent_arguments(train)
    train.add_argument(
        "--obs",
        default="latent",
        type=_renamed("--obs", RENAMED_OBSERVATIONS),
        choices=OBSERVATIONS,
        help="latent: a frozen encoder's latent (--encoder); range-encoder / image-encoder: an "
        "untrained range / image VAE encoder trained end to end (the paper's no-pretraining "
        "agent); ranges: normalised ranges; oracle: privileged state",
    )
    train.add_argument(
        "--encoder",
        type=_encoder,
        default="range-vae-simple-k16-small-objects-x20",
        help="with --obs latent: a bundled model name (lidar-nav models) or "
        "package.module:attribute",
    )
    train.add_argument(
        "--seed", type=NON_NEGATIVE, default=0, help="the agent's and the training envs' seed"
    )
    train.add_argument(
        "--backend", default="analytic", choices=["analytic", "pybullet"], help="lidar backend"
    )
    train.add_argument("--threads", type=POSITIVE, default=1, help="torch threads")
    train.add_argument(
        "--run-dir",
        help="the run folder (default: runs/td3-<room>-<obs>-s<seed>); a folder holding this "
        "very run is resumed",
    )
    train.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --run-dir (default: only when it holds this very run)",
    )
    _add_trust_pickle_option(train)
    _add_fast_cpu_option(train)
    train.set_defaults(run=_train)


def _add_trust_pickle_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="--engine sb3: resuming loads stable-baselines3's model.zip and replay buffer, "
        "which unpickle and could run code; allow it for runs you made yourself (default: "
        "refused)",
    )


def _add_experiment(commands) -> None:
    experiment = commands.add_parser(
        "experiment", help="the paper's RL experiment: setups x seeds, curves and summary"
    )
    experiment.add_argument(
        "--out", default="runs/experiment", help="the experiment folder (created or resumed)"
    )
    _add_agent_arguments(experiment)
    experiment.add_argument(
        "--setups",
        type=_setup_names,
        help="comma-separated setups: the paper's no-pretraining (always on stable-baselines3), "
        "range-vae, image-vae, image-beta-vae, oracle-observation, and "
        "range-vae-small-objects (an encoder that carries the pole), learned-pole-blind (the "
        "same agent with the pole left out of the scans) (default: the paper's five)",
    )
    experiment.add_argument("--seeds", type=POSITIVE, default=3, help="seeds 0..N-1 per setup")
    experiment.add_argument(
        "--workers", type=POSITIVE, default=2, help="runs trained at the same time"
    )
    _add_ray_address(
        experiment, "run each task (a setup's stack of seeds, or one seed) on this Ray cluster"
    )
    experiment.add_argument(
        "--gpus-per-task",
        type=NON_NEGATIVE_NUMBER,
        metavar="GPUS",
        help="with --ray-address: GPUs each task asks Ray for (fractions share a GPU; "
        "default: 1 with --device cuda, else 0, and Ray hides GPUs from tasks that ask for none)",
    )
    experiment.add_argument(
        "--storage",
        help="where the runs train (models, replay buffers, checkpoints): a folder every node "
        "sees or an fsspec URL such as s3://bucket/experiment (default: --out itself)",
    )
    experiment.add_argument(
        "--setup-steps",
        type=_setup_steps,
        action="append",
        default=[],
        metavar="SETUP=STEPS",
        help="another budget for one setup (repeatable; default: --steps for every setup)",
    )
    _add_trust_pickle_option(experiment)
    _add_fast_cpu_option(experiment)
    experiment.set_defaults(run=_experiment)


def _add_bench_encoders(commands) -> None:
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
        type=_folder,
        help="an RL experiment folder (lidar-nav experiment) for the RL column (default: none)",
    )
    bench.add_argument(
        "--seed", type=NON_NEGATIVE, default=0, help="seed of samples, subsets and figures"
    )
    bench.add_argument("--batch-size", type=POSITIVE, default=64, help="scans per model call")
    bench.add_argument("--threads", type=POSITIVE, help="torch threads (default: torch's choice)")
    bench.add_argument(
        "--record-in-sidecars",
        metavar="FOLDER",
        help="also write each bundled encoder's pole figures into its sidecar in FOLDER "
        "(e.g. pretrained) under 'pole_metrics' (default: don't)",
    )
    _add_fast_cpu_option(bench)
    bench.set_defaults(run=_bench_encoders)


def _comma_separated(convert: Callable[[str], Any]) -> Callable[[str], list[Any]]:
    def parse(text: str) -> list[Any]:
        words = [word.strip() for word in text.split(",")]
        if not all(words):
            raise argparse.ArgumentTypeError(f"expected comma-separated values, got {text!r}")
        return [convert(word) for word in words]

    return parse


def _add_sweep_vae(commands) -> None:
    from lidar_nav_envs.vae_training import MODEL_KINDS

    sweep = commands.add_parser(
        "sweep-vae", help="train, export and benchmark a grid of VAEs (workers or Ray)"
    )
    sweep.add_argument(
        "--data", required=True, type=_folder, help="a folder made by lidar-nav collect"
    )
    sweep.add_argument(
        "--out", required=True, help="the sweep folder: sweep.md/json, points/ (resumed)"
    )
    sweep.add_argument("--model", default="image", choices=MODEL_KINDS, help="image or range VAE")
    sweep.add_argument(
        "--latent",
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
    _add_ray_address(sweep, "run one point per task on this Ray cluster")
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
    _add_fast_cpu_option(sweep)
    sweep.set_defaults(run=_sweep_vae)


def _add_pole_curve(commands) -> None:
    curve = commands.add_parser("pole-curve", help="pole metrics over a VAE's training snapshots")
    curve.add_argument(
        "--run-dir",
        required=True,
        action="append",
        type=_folder,
        help="a train-vae run folder with snapshots (repeat to compare runs in one figure)",
    )
    curve.add_argument("--dataset", required=True, help="a dataset folder with a target pole")
    curve.add_argument("--out", required=True, help="folder for pole_curve.csv and .png")
    curve.add_argument(
        "--max-scans", type=POSITIVE, default=4000, help="at most this many scans per split"
    )
    curve.add_argument("--seed", type=NON_NEGATIVE, default=0, help="seed of subsets and probes")
    curve.add_argument("--threads", type=POSITIVE, help="torch threads (default: torch's choice)")
    _add_fast_cpu_option(curve)
    curve.set_defaults(run=_pole_curve)


def _add_export_vae(commands) -> None:
    export = commands.add_parser("export-vae", help="write a run as a bundled model")
    export.add_argument(
        "--run-dir", required=True, type=_folder, help="a run folder of lidar-nav train-vae"
    )
    export.add_argument(
        "--name", required=True, type=_model_name, help="the model's name, e.g. my-vae-k16"
    )
    export.add_argument(
        "--out", default="pretrained", help="folder for <name>.safetensors and <name>.json"
    )
    export.add_argument("--notes", default="", help="free text kept in the sidecar")
    export.set_defaults(run=_export_vae)


def build_parser() -> argparse.ArgumentParser:
    """The ``lidar-nav`` parser: one subcommand per job, each described with an example."""
    parser = _Parser(
        prog=PROGRAM,
        description=textwrap.fill(DESCRIPTION, width=88),
        epilog=EPILOG,
        formatter_class=_HelpFormatter,
    )
    parser.add_argument(
        "--version",
        action="version",
        version=f"%(prog)s {lidar_nav_envs.__version__}",
        help="show the version",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_rollout(commands)
    _add_collect(commands)
    _add_models(commands)
    _add_import_scans(commands)
    _add_train_vae(commands)
    _add_train(commands)
    _add_experiment(commands)
    _add_bench_encoders(commands)
    _add_sweep_vae(commands)
    _add_pole_curve(commands)
    _add_export_vae(commands)
    _describe(commands)
    return parser


def _describe(commands) -> None:
    """Give every subcommand its description, example and help layout (from :data:`COMMANDS`)."""
    for name, command in commands.choices.items():
        description, example = COMMANDS[name]
        command.description = textwrap.fill(description, width=88)
        command.epilog = f"example:\n  {example}"
        command.formatter_class = _HelpFormatter


def main(argv: list[str] | None = None) -> int:
    """Run ``lidar-nav`` with ``argv`` (default: the process's arguments); the exit code.

    Commands that run torch first restart the process with a faster allocator and ask torch
    for huge pages (see ``--no-fast-cpu``), but only when ``argv`` is the process's own: a call
    with an explicit ``argv`` (a test, a script) leaves its process and environment as they
    are."""
    own_process = argv is None
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    if own_process and getattr(args, "fast_cpu", False) and not args.no_fast_cpu:
        from lidar_nav_envs._runtime import enable_huge_pages, reexec_with_fast_allocator

        reexec_with_fast_allocator("lidar_nav_envs.cli", argv)
        enable_huge_pages()
    args.command_line = f"{PROGRAM} " + shlex.join(_portable(argv))  # recorded by some commands
    try:
        return int(args.run(args))
    except USER_ERRORS as error:
        print(f"{PROGRAM} {args.command}: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except Stopped as stopped:
        print(f"{PROGRAM} {args.command}: {stopped}", file=sys.stderr)
        return 128 + stopped.signal
    except KeyboardInterrupt:
        print(f"{PROGRAM} {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception:
        traceback.print_exc()
        print(
            f"{PROGRAM} {args.command}: this is a bug in lidar-nav-envs, not a problem with "
            "your input; please report it with the command line and the traceback above",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
