"""Training TD3 agents as in the paper, with readable evaluations, on one of two engines.

Engines (``engine=``):

- ``"batched"`` (the default wherever it applies): :mod:`lidar_nav_envs.td3`, the same TD3 with
  the whole loop batched (one policy call and one encoder batch per vector step; several seeds
  stacked in one process by :func:`train_agents`); checkpoints in safetensors (no pickle).
- ``"sb3"``: stable-baselines3's ``TD3`` (also the only engine for the end-to-end encoders
  ``"range-encoder"`` / ``"image-encoder"``, whose encoder TD3 trains).

Setups (``observation=``):

- ``"latent"``: a frozen encoder's posterior mean (a bundled name, ``module:attribute`` or an
  object); all sub-envs are encoded in one batch per step
  (:class:`lidar_nav_envs.sb3_adapters.VecLatentObservation`).
- ``"range-encoder"``: the paper's "no pretrained autoencoder" agent: the scan goes into an
  *untrained* encoder of the range VAE's architecture, trained end to end by TD3 as the
  policy's features extractor.
- ``"image-encoder"``: the same with the image VAE's encoder on the occupancy image (slow on a
  CPU).
- ``"ranges"``: normalised ranges straight into the MLP.
- ``"oracle"``: privileged state (:class:`~lidar_nav_envs.wrappers.OracleObservation`), the
  ceiling for any encoder at the same budget.

Actor and critic are two dense layers of 128 units (the paper). An *epoch* is
``epoch_steps`` environment steps (default 2,000, summed over the vector envs); after every
epoch the deterministic policy plays ``eval_episodes`` episodes of a separate env whose episode
``i`` is reset with ``eval_seed + i``, and the mean reward and success rate are logged (CSV,
TensorBoard when installed, the progress bar). The reference agents (random, pole-blind,
scripted oracle) play the same episodes once per run.

A run folder holds ``config.json``, ``evaluations.csv``, ``references.json`` and
``learning_curve.png``; besides, with ``"sb3"``, the policy's weights in ``policy.safetensors``
(what :func:`load_agent_encoder` reads), ``model.zip`` and ``replay_buffer.pkl``
(stable-baselines3's own formats, which unpickle: only resuming reads them, and only with
``trust_pickle=True``) and TensorBoard logs, with ``"batched"`` the engine's ``engine.json`` and
``checkpoint.safetensors``.

The modules, from the configuration up:

- :mod:`~lidar_nav_envs.rl.config`: :class:`AgentConfig`, the setups and engines, a run
  folder's identity (what ``config.json`` records, what a resumed run may change);
- :mod:`~lidar_nav_envs.rl.envs`: the envs of a setup and its frozen encoder;
- :mod:`~lidar_nav_envs.rl.runs`: :class:`RunResult`, the reference agents' levels, the
  learning curve, :func:`summarize`;
- :mod:`~lidar_nav_envs.rl.sb3`: the stable-baselines3 path (:func:`build_agent`, the training
  session, ``policy.safetensors``, :func:`load_agent_encoder`);
- :mod:`~lidar_nav_envs.rl.engine`: the batched engine's path;
- :mod:`~lidar_nav_envs.rl.policy`: :func:`load_agent`, a trained agent of either engine as an
  :class:`AgentPolicy` (``policy(obs) -> action``, ``policy.make_env()``), no pickle;
  :mod:`~lidar_nav_envs.rl.onnx_export` writes one as an ONNX model;
- this package: :func:`train_agent` and :func:`train_agents`, which pick the path.

Importing the package imports neither torch nor stable-baselines3.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from lidar_nav_envs.rl.config import (
    BUDGET_FIELDS,
    END_TO_END_ENCODERS,
    ENGINES,
    OBSERVATIONS,
    RENAMED_ENGINES,
    RENAMED_OBSERVATIONS,
    AgentConfig,
    Engine,
    Observation,
    TrainingRunError,
    holds_this_run,
    recorded_config,
    run_identity,
)
from lidar_nav_envs.rl.engine import train_with_engine
from lidar_nav_envs.rl.envs import make_env, make_vec_env
from lidar_nav_envs.rl.policy import AgentPolicy, load_agent
from lidar_nav_envs.rl.runs import RunResult, plot_learning_curve, reference_evaluations, summarize
from lidar_nav_envs.rl.sb3 import POLICY_WEIGHTS, build_agent, load_agent_encoder, train_with_sb3


def train_agent(
    config: AgentConfig,
    run_dir: str | os.PathLike,
    *,
    resume: bool = False,
    progress: bool = True,
    device: str = "auto",
    trust_pickle: bool = False,
) -> RunResult:
    """Train (or resume) a TD3 agent, evaluating after every epoch; returns the final figures.

    ``device``: the torch device of the networks (``"auto"``: a GPU where torch sees one).
    ``trust_pickle``: resuming a stable-baselines3 run loads its ``model.zip`` and
    ``replay_buffer.pkl``, which unpickle (and so could run code): allowed only with
    ``trust_pickle=True``, for runs you made yourself. The batched engine never needs it.
    """
    if config.engine == "batched":
        (result,) = train_agents(
            config,
            [config.seed],
            run_dir,
            seed_folders=[run_dir],
            resume=resume,
            progress=progress,
            device=device,
        )
        return result
    return train_with_sb3(
        config, run_dir, resume=resume, progress=progress, device=device, trust_pickle=trust_pickle
    )


def train_agents(
    config: AgentConfig,
    seeds: Sequence[int],
    run_dir: str | os.PathLike,
    *,
    seed_folders: Sequence[str | os.PathLike] | None = None,
    resume: bool = False,
    progress: bool = True,
    device: str = "auto",
    trust_pickle: bool = False,
) -> list[RunResult]:
    """Train (or resume) the agents of ``seeds`` for one setup (``config.seed`` is ignored).

    ``trust_pickle`` as for :func:`train_agent` (stable-baselines3 runs only).

    The batched engine trains the seeds together in one process (the engine's state in
    ``run_dir``); stable-baselines3 trains them one after the other. Each seed's run folder
    (``seed_folders``, default ``run_dir/seed-<k>``) holds ``config.json`` (the config with
    that seed), ``evaluations.csv``, ``references.json`` and ``learning_curve.png``.
    """
    seeds = [int(s) for s in seeds]
    folders = [Path(f) for f in seed_folders] if seed_folders else None
    folders = folders or [Path(run_dir) / f"seed-{s}" for s in seeds]
    if len(folders) != len(seeds) or len(set(seeds)) != len(seeds):
        raise TrainingRunError(
            f"train_agents needs distinct seeds and one folder per seed; got seeds {seeds} and "
            f"{len(folders)} folders"
        )
    configs = [replace(config, seed=s) for s in seeds]
    if config.engine == "sb3":
        return [
            train_with_sb3(
                c, f, resume=resume, progress=progress, device=device, trust_pickle=trust_pickle
            )
            for c, f in zip(configs, folders, strict=True)
        ]
    return train_with_engine(configs, Path(run_dir), folders, resume, progress, device)


__all__ = [
    "BUDGET_FIELDS",
    "END_TO_END_ENCODERS",
    "ENGINES",
    "OBSERVATIONS",
    "POLICY_WEIGHTS",
    "RENAMED_ENGINES",
    "RENAMED_OBSERVATIONS",
    "AgentConfig",
    "AgentPolicy",
    "Engine",
    "Observation",
    "RunResult",
    "TrainingRunError",
    "build_agent",
    "holds_this_run",
    "load_agent",
    "load_agent_encoder",
    "make_env",
    "make_vec_env",
    "plot_learning_curve",
    "recorded_config",
    "reference_evaluations",
    "run_identity",
    "summarize",
    "train_agent",
    "train_agents",
]
