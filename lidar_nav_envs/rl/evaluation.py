"""Evaluating any agent, trained or reference, on any env its observation fits, beside the
reference agents on the very same episodes (episode ``i`` reset with ``seed + i``).

A trained agent is an :class:`~lidar_nav_envs.rl.policy.AgentPolicy` (:func:`load_agent`): it
plays in the env that :meth:`~lidar_nav_envs.rl.policy.AgentPolicy.make_env` builds (its own
observation pipeline on ``env_id``, which may be another env than the one it trained on:
transfer), ``num_envs`` episodes at a time, one batched ``act`` per step. A reference agent
(:data:`~lidar_nav_envs.agents.REFERENCE_AGENTS`) plays in the env's raw scan observation.
Both go through :func:`lidar_nav_envs.episodes.play_episodes`, the one episode loop.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from lidar_nav_envs.agents import REFERENCE_AGENTS, make_reference_agent
from lidar_nav_envs.episodes import (
    Ended,
    Evaluation,
    Watch,
    evaluate,
    evaluate_batched,
    evaluate_references,
)
from lidar_nav_envs.registration import SIMULATED_ENV_IDS

DEFAULT_BACKEND = "analytic"
"""The lidar backend of a reference agent's env where none is asked for (a trained agent's
default is its run's)."""


def backend_kwargs(env_id: str, backend: str | None) -> dict[str, Any]:
    """``{"backend": backend}`` for a simulated env id; ``{}`` where none is given.

    Raises:
        ValueError: a backend for an env that replays recordings (it has none to choose).
    """
    if backend is None:
        return {}
    if env_id not in SIMULATED_ENV_IDS:
        raise ValueError(
            f"{env_id} replays recorded scans and has no lidar backend to choose; the backend "
            f"({backend}) applies to {', '.join(SIMULATED_ENV_IDS)}"
        )
    return {"backend": backend}


def agent_env_id(agent: Any, env_id: str | None) -> str:
    """The env an agent plays: ``env_id``, else a trained agent's own, else SimpleRoom-v0."""
    if env_id is not None:
        return env_id
    if isinstance(agent, str):
        return "SimpleRoom-v0"
    return str(agent.config.env_id)


def agent_name(agent: Any) -> str:
    """A reference agent's name, or ``run folder (observation[, encoder])`` of a trained one."""
    if isinstance(agent, str):
        return agent
    config = agent.config
    what = config.observation + (f", {config.encoder}" if config.observation == "latent" else "")
    return f"{agent.run_dir} ({what})"


def agent_backend(agent: Any, env_id: str, backend: str | None = None) -> str | None:
    """The lidar backend an agent plays ``env_id`` with: ``backend``, else a trained agent's
    run's, else :data:`DEFAULT_BACKEND`; ``None`` for an env that replays recordings."""
    if backend is not None:
        backend_kwargs(env_id, backend)  # refused for a replay env
        return backend
    if env_id not in SIMULATED_ENV_IDS:
        return None
    return DEFAULT_BACKEND if isinstance(agent, str) else str(agent.config.backend)


def reference_env(env_id: str, backend: str | None = None, **kwargs: Any) -> gym.Env:
    """The env with its raw scan observation, for the reference agents (``backend``: see
    :func:`agent_backend`; ``kwargs``: to ``gymnasium.make``, e.g. ``render_mode``)."""
    backend = agent_backend(REFERENCE_AGENTS[0], env_id, backend)
    return gym.make(env_id, **backend_kwargs(env_id, backend), **kwargs)


def check_agent(agent: Any) -> Any:
    """``agent`` itself: a reference agent's name or a loaded agent (else a ``ValueError``)."""
    if isinstance(agent, str) and agent not in REFERENCE_AGENTS:
        raise ValueError(
            f"unknown reference agent {agent!r}; choose one of {', '.join(REFERENCE_AGENTS)} "
            "or load a run folder with lidar_nav_envs.rl.policy.load_agent"
        )
    return agent


def evaluate_agent(
    agent: Any,
    *,
    env_id: str | None = None,
    episodes: int,
    seed: int,
    backend: str | None = None,
    num_envs: int = 8,
    render_mode: str | None = None,
    watch: Watch | None = None,
    ended: Ended | None = None,
    progress: bool = False,
) -> Evaluation:
    """``agent`` (a reference agent's name or a loaded trained agent) on ``episodes``
    episodes of ``env_id`` (default: the agent's own), episode ``i`` reset with ``seed + i``.

    ``backend``: the lidar backend of a simulated env (default: the run's, or
    :data:`DEFAULT_BACKEND` for a reference agent). ``num_envs``: envs a trained agent plays
    at once (a reference agent plays one episode at a time). ``render_mode``, ``watch``,
    ``ended``: to film the episodes (see :func:`lidar_nav_envs.episodes.play_episodes`).

    Raises:
        ValueError: an unknown reference agent, or an env the agent's observation does not fit.
    """
    agent = check_agent(agent)
    env_id = agent_env_id(agent, env_id)
    backend = agent_backend(agent, env_id, backend)
    name = agent_name(agent)
    episode_args: dict[str, Any] = dict(
        episodes=episodes, seed=seed, name=name, watch=watch, ended=ended, progress=progress
    )
    if isinstance(agent, str):
        env = reference_env(env_id, backend, render_mode=render_mode)
        try:
            return evaluate(make_reference_agent(agent, env), env, **episode_args)
        finally:
            env.close()
    kwargs = {**backend_kwargs(env_id, backend), "render_mode": render_mode}
    envs: list[gym.Env] = []
    try:
        for _ in range(max(1, min(num_envs, episodes))):
            envs.append(agent.make_env(env_id, **kwargs))
        return evaluate_batched(agent.act, envs, **episode_args)
    finally:
        for env in envs:
            env.close()


def reference_levels_on(
    env_id: str, *, episodes: int, seed: int, backend: str | None = None, progress: bool = False
) -> dict[str, Evaluation]:
    """Every reference agent on ``env_id``'s episodes ``seed + i`` (see :func:`reference_env`)."""
    env = reference_env(env_id, backend)
    try:
        return evaluate_references(env, episodes=episodes, seed=seed, progress=progress)
    finally:
        env.close()


__all__ = [
    "DEFAULT_BACKEND",
    "agent_backend",
    "agent_env_id",
    "agent_name",
    "backend_kwargs",
    "check_agent",
    "evaluate_agent",
    "reference_env",
    "reference_levels_on",
]
