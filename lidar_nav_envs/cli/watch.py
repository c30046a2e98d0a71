"""``lidar-nav evaluate`` and ``rollout``: score an agent (a trained run or a reference agent)
on seeded episodes beside the reference agents, and film its episodes.

Both take ``--agent RUN_OR_REFERENCE`` (:func:`_agent`): a run folder (a ``lidar-nav train``
run, or one seed's folder of ``lidar-nav experiment``) or a reference agent's name, and play it
on ``--env`` (default: the run's own env) through :mod:`lidar_nav_envs.rl.evaluation`."""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path
from typing import Any

from lidar_nav_envs.agents import REFERENCE_AGENTS
from lidar_nav_envs.cli._common import (
    NON_NEGATIVE,
    POSITIVE,
    POSITIVE_NUMBER,
    CliError,
    known_env_id,
)

COMMANDS: dict[str, tuple[str, str]] = {
    "evaluate": (
        "Score an agent (a training run's folder, an experiment's seed folder, or a reference "
        "agent) on seeded episodes of any env its observation fits: success, collision and "
        "timeout rates and targets per episode with 95 % intervals, beside the reference agents "
        "on the same episodes; a table on stdout and, with --out, a JSON record.",
        "lidar-nav evaluate --agent runs/agent --env ClutteredRoom-v0 --episodes 100 "
        "--out eval.json",
    ),
    "rollout": (
        "Film an agent's episodes (a training run's folder or a reference agent: random, "
        "pole-blind or the scripted oracle): the top-down view beside what the agent sees (the "
        "occupancy image and, for a VAE encoder, its reconstruction), each episode's outcome "
        "written in the frame; print every episode's outcome; a GIF or, with the video extra, "
        "an MP4.",
        "lidar-nav rollout --env ClutteredRoom-v0 --agent pole-blind --episodes 3 --out run.gif",
    ),
}
"""Each command's description and example, as its ``--help`` shows them."""


def _agent_spec(text: str) -> str:
    """A reference agent's name or an existing folder (loaded when the command runs)."""
    if text in REFERENCE_AGENTS or Path(text).is_dir():
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r} is neither a reference agent ({', '.join(REFERENCE_AGENTS)}) nor a run "
        "folder (a lidar-nav train run, or a seed folder of lidar-nav experiment)"
    )


def _add_agent_arguments(parser: argparse.ArgumentParser, *, default_agent: str | None) -> None:
    """The flags ``evaluate`` and ``rollout`` share: who plays, where, which episodes."""
    parser.add_argument(
        "--agent",
        type=_agent_spec,
        required=default_agent is None,
        default=default_agent,
        metavar="RUN_OR_REFERENCE",
        help=f"a run folder, or a reference agent: {', '.join(REFERENCE_AGENTS)}",
    )
    parser.add_argument(
        "--env",
        type=known_env_id,
        help="the env id to play (default: the run's own env; SimpleRoom-v0 for a reference "
        "agent); another env than the run's scores transfer",
    )
    parser.add_argument(
        "--backend",
        choices=["pybullet", "analytic"],
        help="lidar backend of a simulated env (default: the run's; analytic for a reference "
        "agent)",
    )
    parser.add_argument(
        "--seed", type=NON_NEGATIVE, default=0, help="episode i is reset with seed + i"
    )
    parser.add_argument(
        "--trust-pickle",
        action="store_true",
        help="load a stable-baselines3 run that has only model.zip (it unpickles and could run "
        "code): for runs you made yourself (default: refused)",
    )


def _agent(args: argparse.Namespace) -> Any:
    """The reference agent's name, or the trained agent of the run folder ``--agent``."""
    if args.agent in REFERENCE_AGENTS:
        return args.agent
    from lidar_nav_envs.rl.policy import load_agent

    return load_agent(args.agent, trust_pickle=args.trust_pickle)


# -- evaluate ---------------------------------------------------------------------------------


def add_evaluate(commands) -> None:
    evaluate = commands.add_parser(
        "evaluate", help="score an agent beside the reference agents, with confidence intervals"
    )
    _add_agent_arguments(evaluate, default_agent=None)
    evaluate.add_argument("--episodes", type=POSITIVE, default=100, help="episodes per agent")
    evaluate.add_argument(
        "--num-envs",
        type=POSITIVE,
        default=8,
        help="envs a trained agent plays at once (one batched policy call per step)",
    )
    evaluate.add_argument(
        "--out",
        help="a JSON file for the figures, the outcome of every episode and the command line "
        "(default: the table only)",
    )
    evaluate.set_defaults(run=_evaluate)


def _evaluate(args: argparse.Namespace) -> int:
    from lidar_nav_envs.episodes import INTERVAL_METHODS, evaluation_table
    from lidar_nav_envs.intervals import DEFAULT_CONFIDENCE
    from lidar_nav_envs.io import write_json
    from lidar_nav_envs.rl.evaluation import (
        agent_backend,
        agent_env_id,
        evaluate_agent,
        reference_levels_on,
    )

    if args.out and Path(args.out).suffix.lower() != ".json":
        raise CliError(f"--out {args.out}: the evaluation is written as JSON (a .json file)")
    agent = _agent(args)
    env_id = agent_env_id(agent, args.env)
    backend = agent_backend(agent, env_id, args.backend)
    print(
        f"{args.episodes} episodes of {_where(env_id, backend)} from seed {args.seed}", flush=True
    )
    played = evaluate_agent(
        agent,
        env_id=env_id,
        episodes=args.episodes,
        seed=args.seed,
        backend=backend,
        num_envs=args.num_envs,
        progress=True,
    )
    references = reference_levels_on(
        env_id, episodes=args.episodes, seed=args.seed, backend=backend, progress=True
    )
    others = [ev for name, ev in references.items() if name != played.agent]
    print(evaluation_table([played, *others]))
    if args.out:
        record = {
            "command": args.command_line,
            "agent": args.agent,
            "env_id": env_id,
            "backend": backend,
            "episodes": args.episodes,
            "seed": args.seed,
            "confidence": DEFAULT_CONFIDENCE,
            "intervals": INTERVAL_METHODS,
            "evaluation": played.summary(),
            "references": {name: ev.summary() for name, ev in references.items()},
            "machine": _machine_of(agent),
        }
        print(f"written to {write_json(args.out, record)}")
    return 0


def _machine_of(agent: Any) -> dict[str, Any]:
    """What ran an evaluation: a trained agent's at the precision its run recorded."""
    from lidar_nav_envs._runtime import machine_record
    from lidar_nav_envs.rl.config import run_precision

    config = getattr(agent, "config", None)
    return machine_record(precision=run_precision(config) if config is not None else None)


# -- rollout ----------------------------------------------------------------------------------


def add_rollout(commands) -> None:
    rollout = commands.add_parser(
        "rollout", help="film an agent's episodes (top-down and its view), print their outcomes"
    )
    _add_agent_arguments(rollout, default_agent="random")
    rollout.add_argument("--episodes", type=POSITIVE, default=3, help="episodes to film")
    rollout.add_argument(
        "--out",
        default="outputs/rollout.gif",
        help="the video: .gif, or .mp4 with the video extra (pip install 'lidar-nav-envs[video]')",
    )
    rollout.add_argument(
        "--fps", type=POSITIVE_NUMBER, default=2.0, help="frames (targets) per second"
    )
    rollout.set_defaults(run=_rollout)


def _rollout(args: argparse.Namespace) -> int:
    from lidar_nav_envs.rl.evaluation import agent_backend, agent_env_id, evaluate_agent
    from lidar_nav_envs.video import EpisodeFilm, VideoWriter, agent_view

    writer = VideoWriter(args.out, fps=args.fps)  # a bad suffix or a missing extra: now
    agent = _agent(args)
    env_id = agent_env_id(agent, args.env)
    backend = agent_backend(agent, env_id, args.backend)
    encoder = None if isinstance(agent, str) else agent.encoder
    film: EpisodeFilm | None = None
    rooms: dict[int, str] = {}

    def watch(episode: int, env) -> None:
        nonlocal film
        if film is None:
            view = agent_view(env.unwrapped.lidar, encoder, seed=args.seed)
            title = f"{args.agent} on {_where(env_id, backend)}"
            film = EpisodeFilm(writer, view, title=title, episodes=args.episodes)
        if episode not in rooms:
            rooms[episode] = _room_words(env)
        film.watch(episode, env)

    def ended(episode: int, played) -> None:
        assert film is not None  # watch came first
        film.ended(episode, played)

    with writer:
        result = evaluate_agent(
            agent,
            env_id=env_id,
            episodes=args.episodes,
            seed=args.seed,
            backend=backend,
            num_envs=1,
            render_mode="rgb_array",
            watch=watch,
            ended=ended,
        )
        path = writer.close()
    for episode, (outcome, targets) in enumerate(zip(result.outcomes, result.targets, strict=True)):
        print(f"episode {episode:3d}: {outcome:9s} after {targets:2d} targets ({rooms[episode]})")
    events = Counter(result.outcomes)
    print(
        f"\n{args.agent} agent on {_where(env_id, backend)}, {result.episodes} episodes: "
        + ", ".join(f"{k} {v / result.episodes:.0%}" for k, v in sorted(events.items()))
    )
    width, height = writer.size or (0, 0)
    print(
        f"{result.episodes} episodes filmed to {path} ({writer.count} frames, {width} x {height})"
    )
    return 0


def _where(env_id: str, backend: str | None) -> str:
    """``SimpleRoom-v0 (analytic)``, or the env id alone for a replay (it has no backend)."""
    return env_id + (f" ({backend})" if backend else "")


def _room_words(env) -> str:
    """``room 5.2 m x 6.1 m`` for a simulated room (its interior), else the env's name."""
    size = getattr(getattr(env.unwrapped, "world", None), "size", None)
    if size is None:
        return type(env.unwrapped).__name__
    width, height = size
    return f"room {width:.1f} m x {height:.1f} m"
