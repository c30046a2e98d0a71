"""``lidar-nav rollout``, ``train`` and ``experiment``: play a reference agent, train a TD3
agent on one observation, and run the paper's RL experiment (setups x seeds).

``train`` and ``experiment`` share the agent flags (:func:`_add_agent_arguments`), which one
function turns into an :class:`~lidar_nav_envs.rl.AgentConfig` (:func:`_agent_config`)."""

from __future__ import annotations

import argparse
import re
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs.cli._common import (
    NON_NEGATIVE,
    NON_NEGATIVE_NUMBER,
    POSITIVE,
    CliError,
    add_fast_cpu_option,
    add_ray_address,
    bundled_name,
    renamed,
    set_torch_threads,
)
from lidar_nav_envs.io import write_gif

COMMANDS: dict[str, tuple[str, str]] = {
    "rollout": (
        "Play a reference agent (random, pole-blind or the scripted oracle) for some episodes, "
        "print every episode's outcome and render the first episode as a GIF.",
        "lidar-nav rollout --env ClutteredRoom-v0 --agent pole-blind --episodes 10",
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
}
"""Each command's description and example, as its ``--help`` shows them."""


def _env_id(text: str) -> str:
    from lidar_nav_envs.registration import ENV_IDS

    if text not in ENV_IDS:
        raise argparse.ArgumentTypeError(
            f"unknown env id {text!r}; choose one of {', '.join(ENV_IDS)}"
        )
    return text


# -- rollout ----------------------------------------------------------------------------------


def add_rollout(commands) -> None:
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


def _rollout(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import lidar_nav_envs  # noqa: F401  (registers the ids)
    from lidar_nav_envs.agents import evaluate, make_reference_agent

    env = gym.make(args.env, backend=args.backend, render_mode="rgb_array")
    frames: list[np.ndarray] = []
    rooms: dict[int, tuple[float, float]] = {}

    def watch(episode: int, env: gym.Env) -> None:
        rooms.setdefault(episode, tuple(env.unwrapped.world.size))
        if episode == 0:
            frames.append(env.render())

    try:
        agent = make_reference_agent(args.agent, env)
        result = evaluate(
            agent, env, episodes=args.episodes, seed=args.seed, name=args.agent, watch=watch
        )
    finally:
        env.close()
    for episode, (outcome, targets) in enumerate(zip(result.outcomes, result.targets, strict=True)):
        width, height = rooms[episode]
        print(
            f"episode {episode:3d}: {outcome:9s} after {targets:2d} targets "
            f"(room {width:.1f} m x {height:.1f} m)"
        )
    events = Counter(result.outcomes)
    print(
        f"\n{args.agent} agent on {args.env} ({args.backend}), {result.episodes} episodes: "
        + ", ".join(f"{k} {v / result.episodes:.0%}" for k, v in sorted(events.items()))
    )
    path = write_gif(Path(args.output), frames, fps=2)
    print(f"first episode rendered to {path}")
    return 0


# -- the agent flags train and experiment share -----------------------------------------------


def _device(text: str) -> str:
    if not re.fullmatch(r"auto|cpu|mps|(cuda|xpu)(:\d+)?", text):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a torch device; use auto, cpu, cuda or cuda:N"
        )
    return text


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
        num_envs=args.envs,
        batch_size=args.batch_size,
        gradient_steps=args.gradient_steps,
        goal_in_observation=args.goal,
        target_in_scan=not args.hide_target,
        engine=args.engine,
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
    """``fast engine, 8 envs, batch 128, update-to-data ratio 0.5``."""
    engine = "fast engine" if config.engine == "fast" else "stable-baselines3"
    return (
        f"{engine}, {config.num_envs} envs, batch {config.batch_size}, update-to-data ratio "
        f"{config.utd_ratio:g}"
    )


# -- train ------------------------------------------------------------------------------------


def _encoder_spec(text: str) -> str:
    """A bundled model's name or ``package.module:attribute`` (imported when training starts)."""
    if ":" in text:
        module, _, attribute = text.partition(":")
        if not module or not attribute:
            raise argparse.ArgumentTypeError(
                f"expected package.module:attribute or a bundled name, got {text!r}"
            )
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
    add_fast_cpu_option(train)
    train.set_defaults(run=_train)


def _train(args: argparse.Namespace) -> int:
    from lidar_nav_envs.rl import holds_this_run, summarize, train_agent

    set_torch_threads(args.threads)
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
    setup, _, steps = text.partition("=")
    if not steps.isdigit() or int(steps) < 1:
        raise argparse.ArgumentTypeError(f"expected SETUP=STEPS (STEPS >= 1), got {text!r}")
    return _setup(setup), int(steps)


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
        "range-vae-small-objects (an encoder that carries the pole), learned-pole-blind (the "
        "same agent with the pole left out of the scans) (default: the paper's five)",
    )
    experiment.add_argument("--seeds", type=POSITIVE, default=3, help="seeds 0..N-1 per setup")
    experiment.add_argument(
        "--workers", type=POSITIVE, default=2, help="runs trained at the same time"
    )
    add_ray_address(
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
    add_fast_cpu_option(experiment)
    experiment.set_defaults(run=_experiment)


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
