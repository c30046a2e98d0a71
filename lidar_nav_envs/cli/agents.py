"""``lidar-nav train`` and ``experiment``: train a TD3 agent on one observation, and run the
paper's RL experiment (setups x seeds). Playing, scoring and filming agents: :mod:`.watch`.

``train`` and ``experiment`` share the agent flags (:func:`_add_agent_arguments`), which one
function turns into an :class:`~lidar_nav_envs.rl.AgentConfig` (:func:`_agent_config`)."""

from __future__ import annotations

import argparse
import os
import re
from pathlib import Path
from typing import Any

from lidar_nav_envs.cli._common import (
    NON_NEGATIVE,
    NON_NEGATIVE_NUMBER,
    POSITIVE,
    CliError,
    add_fast_cpu_option,
    add_ray_address,
    bundled_name,
    known_env_id,
    precision,
    renamed,
)

COMMANDS: dict[str, tuple[str, str]] = {
    "train": (
        "Train a TD3 agent (the paper's RL setup) on one observation: a frozen encoder's latent, "
        "an untrained encoder trained end to end, normalised ranges or the privileged oracle "
        "state; evaluated on seeded episodes after every epoch, beside the reference agents. "
        "Runs on the batched engine (stable-baselines3 with --engine sb3).",
        "lidar-nav train --obs latent --encoder range-vae-simple-k16 --steps 30000 --seed 1",
    ),
    "experiment": (
        "The paper's RL experiment: setups x seeds, each seed with its own run folder "
        "(resumable; the batched engine trains a setup's seeds together), in parallel workers or "
        "on a Ray cluster; writes curves, a figure and a summary. --setup NAME=ENCODER adds a "
        "setup of any encoder spec, with its own learned pole-blind control NAME-pole-blind.",
        "lidar-nav experiment --setups range-vae,image-vae --seeds 3 --out runs/experiment",
    ),
}
"""Each command's description and example, as its ``--help`` shows them."""


# -- the agent flags train and experiment share -----------------------------------------------


def _device(text: str) -> str:
    if not re.fullmatch(r"auto|cpu|mps|(cuda|xpu)(:\d+)?", text):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a torch device; use auto, cpu, cuda or cuda:N"
        )
    return text


def _add_agent_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags ``train`` and ``experiment`` share (one :func:`_agent_config` reads them)."""
    from lidar_nav_envs.rl import ENGINES, RENAMED_ENGINES, AgentConfig

    parser.add_argument(
        "--env", type=known_env_id, default="SimpleRoom-v0", help="the env id to train in"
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
        type=renamed("--engine", RENAMED_ENGINES),
        choices=ENGINES,
        help="batched: the package's TD3 (lidar_nav_envs.td3), seeds and envs in batches; sb3: "
        "stable-baselines3's TD3 (default: batched, except for the end-to-end encoders --obs "
        "range-encoder/image-encoder, which only sb3 trains)",
    )
    parser.add_argument(
        "--num-envs",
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
        help="gradient updates per vector step; the update-to-data ratio is this / --num-envs",
    )
    parser.add_argument(
        "--device",
        type=_device,
        default="auto",
        help="torch device of the networks: auto (a GPU where torch sees one), cpu, cuda",
    )
    parser.add_argument(
        "--encoder-precision",
        type=precision,
        default=defaults.encoder_precision,
        metavar="{fp32,bf16}",
        help="the frozen encoder's precision (--obs latent): fp32, or bf16 autocast (faster on "
        "CPUs with AMX or AVX512-BF16, slower where torch emulates it, and another run than "
        "fp32); recorded, and used again wherever the run loads (default: fp32 on every machine)",
    )
    parser.add_argument(
        "--threads",
        type=POSITIVE,
        default=defaults.torch_threads,
        help="torch threads of each training run, set while it trains and recorded (another "
        "count is another run: latents differ by about 1e-6 and TD3 amplifies it; Python's "
        "train_agent takes the same from AgentConfig.torch_threads)",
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


def _add_trust_pickle_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="--engine sb3: resuming loads stable-baselines3's model.zip and replay buffer, "
        "which unpickle and could run code; allow it for runs you made yourself (default: "
        "refused)",
    )


def _agent_config(args: argparse.Namespace, **fields: Any):
    """The :class:`~lidar_nav_envs.rl.AgentConfig` of the shared agent flags, plus ``fields``."""
    from lidar_nav_envs.rl import AgentConfig

    return AgentConfig(
        env_id=args.env,
        total_steps=args.steps,
        epoch_steps=args.epoch_steps,
        eval_episodes=args.eval_episodes,
        num_envs=args.num_envs,
        batch_size=args.batch_size,
        gradient_steps=args.gradient_steps,
        goal_in_observation=args.goal,
        target_in_scan=not args.hide_target,
        engine=args.engine,
        encoder_precision=args.encoder_precision,
        torch_threads=args.threads,
        **fields,
    )


def _usable_device(device: str) -> str:
    """``device`` where torch can use it (a one-line error where it cannot)."""
    from lidar_nav_envs._runtime import resolve_device

    resolved = resolve_device(device)
    if resolved.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise CliError(f"--device {device}: torch sees no CUDA GPU here; use cpu or auto")
    return resolved


def _engine_words(config) -> str:
    """``batched engine, 8 envs, batch 128, update-to-data ratio 0.5``."""
    engine = "batched engine" if config.engine == "batched" else "stable-baselines3"
    return (
        f"{engine}, {config.num_envs} envs, batch {config.batch_size}, update-to-data ratio "
        f"{config.utd_ratio:g}"
    )


# -- train ------------------------------------------------------------------------------------


def _encoder_spec(text: str) -> str:
    """An encoder spec: a bundled model's name, ``package.module:attribute`` or a model exported
    by ``export-vae`` (``FOLDER/NAME``); the last two are resolved when training starts."""
    if ":" in text:
        module, _, attribute = text.partition(":")
        if not module or not attribute:
            raise argparse.ArgumentTypeError(
                f"expected package.module:attribute, FOLDER/NAME or a bundled name, got {text!r}"
            )
        return text
    if "/" in text or os.sep in text:
        return text
    return bundled_name(text)


def add_train(commands) -> None:
    from lidar_nav_envs.rl import OBSERVATIONS, RENAMED_OBSERVATIONS

    train = commands.add_parser("train", help="train a TD3 agent (the paper's RL setup)")
    _add_agent_arguments(train)
    train.add_argument(
        "--obs",
        default="latent",
        type=renamed("--obs", RENAMED_OBSERVATIONS),
        choices=OBSERVATIONS,
        help="latent: a frozen encoder's latent (--encoder); range-encoder / image-encoder: an "
        "untrained range / image VAE encoder trained end to end (the paper's no-pretraining "
        "agent); ranges: normalised ranges; oracle: privileged state",
    )
    train.add_argument(
        "--encoder",
        type=_encoder_spec,
        default="range-vae-simple-k16-small-objects-x20",
        help="with --obs latent: a bundled model name (lidar-nav models), "
        "package.module:attribute or a model exported by export-vae (FOLDER/NAME)",
    )
    train.add_argument(
        "--seed", type=NON_NEGATIVE, default=0, help="the agent's and the training envs' seed"
    )
    train.add_argument(
        "--backend", default="analytic", choices=["analytic", "pybullet"], help="lidar backend"
    )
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
    add_fast_cpu_option(train)
    train.set_defaults(run=_train)


def _train(args: argparse.Namespace) -> int:
    from lidar_nav_envs.rl import holds_this_run, summarize, train_agent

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


# -- experiment -------------------------------------------------------------------------------


def _setup(name: str) -> str:
    from lidar_nav_envs.experiment import RENAMED_SETUPS, SETUPS

    if name in RENAMED_SETUPS:
        raise argparse.ArgumentTypeError(f"the setup {name} is now called {RENAMED_SETUPS[name]}")
    if name not in SETUPS:
        raise argparse.ArgumentTypeError(f"unknown setup {name!r}; choose from {', '.join(SETUPS)}")
    return name


def _setup_names(text: str) -> list[str]:
    """Comma-separated setup names of the paper's experiment (old names with a notice)."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise argparse.ArgumentTypeError("names no setup")
    return [_setup(name) for name in names]


def _setup_steps(text: str) -> tuple[str, int]:
    """``SETUP=STEPS``: a bundled setup or an ``--setup`` NAME (checked against the chosen ones
    in :func:`_experiment`); an old setup name is refused with its new one."""
    from lidar_nav_envs.experiment import RENAMED_SETUPS

    setup, _, steps = text.partition("=")
    if not setup or not steps.isdigit() or int(steps) < 1:
        raise argparse.ArgumentTypeError(f"expected SETUP=STEPS (STEPS >= 1), got {text!r}")
    if setup in RENAMED_SETUPS:
        raise argparse.ArgumentTypeError(f"the setup {setup} is now called {RENAMED_SETUPS[setup]}")
    return setup, int(steps)


def _encoder_setup(text: str) -> tuple[str, str]:
    """``NAME=ENCODER`` (both non-empty); the library checks the name and resolves the spec."""
    name, _, encoder = text.partition("=")
    if not name or not encoder:
        raise argparse.ArgumentTypeError(
            f"expected NAME=ENCODER (ENCODER: a bundled model, package.module:attribute or an "
            f"exported FOLDER/NAME), got {text!r}"
        )
    return name, encoder


def add_experiment(commands) -> None:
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
        "range-vae-small-objects and image-vae-small-objects (encoders that carry the pole), "
        "learned-pole-blind and image-vae-small-objects-pole-blind (the same agents with the "
        "pole left out of the scans) (default: range-vae-small-objects,learned-pole-blind,"
        "range-vae,image-vae: the latent that carries the pole, its learned control and the "
        "paper's two VAEs, all on the batched engine; no-pretraining trains at a few env steps "
        "per second and runs only when named)",
    )
    experiment.add_argument(
        "--setup",
        type=_encoder_setup,
        action="append",
        default=[],
        dest="encoder_setups",
        metavar="NAME=ENCODER",
        help="also train a setup NAME on the latent of ENCODER (any encoder spec: a bundled "
        "model, package.module:attribute, an exported FOLDER/NAME) beside --setups, with its "
        "own learned pole-blind control NAME-pole-blind (the same encoder, the pole left out "
        "of the scans) (repeatable; default: none)",
    )
    experiment.add_argument("--seeds", type=POSITIVE, default=3, help="seeds 0..N-1 per setup")
    experiment.add_argument(
        "--workers", type=POSITIVE, default=2, help="runs trained at the same time"
    )
    add_ray_address(
        experiment, "run each job (a setup's stack of seeds, or one seed) on this Ray cluster"
    )
    experiment.add_argument(
        "--gpus-per-job",
        type=NON_NEGATIVE_NUMBER,
        metavar="GPUS",
        help="with --ray-address: GPUs each job asks Ray for (fractions share a GPU; "
        "default: 1 with --device cuda, else 0, and Ray hides GPUs from jobs that ask for none)",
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
        help="another budget for one setup, a --setup NAME's also for its control "
        "(repeatable; default: --steps for every setup)",
    )
    _add_trust_pickle_option(experiment)
    add_fast_cpu_option(experiment)
    experiment.set_defaults(run=_experiment)


def _plural(count: int, noun: str) -> str:
    return f"{count} {noun}" + ("" if count == 1 else "s")


def _print_task_result(summary: dict) -> None:
    """One line per finished experiment job: its setup, seeds and final success rates."""
    finals = ", ".join(
        f"seed {seed} {rate:.2f}"
        for seed, rate in zip(summary["seeds"], summary["final_success_rates"], strict=True)
    )
    print(f"finished {summary['setup']}: final success {finals}", flush=True)


def _experiment(args: argparse.Namespace) -> int:
    from lidar_nav_envs.experiment import (
        DEFAULT_SETUPS,
        SETUPS,
        EncoderSetup,
        run_experiment,
        with_encoder_setups,
    )

    setups = {name: dict(SETUPS[name]) for name in args.setups or DEFAULT_SETUPS}
    given = dict(args.setup_steps)
    encoder_setups = [
        EncoderSetup(name, encoder, total_steps=given.get(name))
        for name, encoder in args.encoder_setups
    ]
    controls = {setup.control: setup.name for setup in encoder_setups}
    for setup, steps in given.items():
        if setup in controls:
            raise CliError(
                f"--setup-steps names the control {setup!r}, which trains as long as its setup: "
                f"give --setup-steps {controls[setup]}={steps}"
            )
        if setup not in setups and setup not in controls.values():
            raise CliError(
                f"--setup-steps names {setup!r}, which is not among the chosen setups "
                f"({', '.join([*setups, *controls.values()])}); add it to --setups or --setup"
            )
        if setup in setups:
            setups[setup]["total_steps"] = steps
    # every setup with its budget; refuses clashing names and encoders that do not resolve
    budgets = {
        name: overrides.get("total_steps", args.steps)
        for name, overrides in with_encoder_setups(setups, encoder_setups).items()
    }
    if args.gpus_per_job is not None and not args.ray_address:
        raise CliError(
            "--gpus-per-job is what each Ray task asks for: give it with --ray-address "
            "(on this machine every job sees its GPUs; choose one with --device)"
        )
    base = _agent_config(args)
    seeds = list(range(args.seeds))
    steps = (
        f"{next(iter(budgets.values()))} steps each"
        if len(set(budgets.values())) == 1
        else "steps " + ", ".join(f"{name} {budget}" for name, budget in budgets.items())
    )
    where = "on Ray" if args.ray_address else _plural(args.workers, "worker")
    print(
        f"{_plural(len(budgets), 'setup')} x {_plural(len(seeds), 'seed')}, {steps}, {where}; "
        f"results in {args.out}",
        flush=True,
    )
    summary = run_experiment(
        args.out,
        setups=setups,
        encoder_setups=encoder_setups,
        seeds=seeds,
        base=base,
        workers=args.workers,
        ray_address=args.ray_address,
        storage=args.storage,
        # On Ray the jobs' nodes, not this one, must have the GPU.
        device=args.device if args.ray_address else _usable_device(args.device),
        gpus_per_job=args.gpus_per_job,
        on_result=_print_task_result,
        trust_pickle=args.trust_pickle,
    )
    print((Path(args.out) / "summary.md").read_text())
    print(f"figure: {Path(args.out) / 'curves.png'}; {len(summary)} setups")
    return 0
