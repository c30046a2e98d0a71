"""Training TD3 agents as in the paper, with readable evaluations, on one of two engines.

Engines (``engine=``):

- ``"fast"`` (the default wherever it applies): :mod:`lidar_nav_envs.td3`, the same TD3 with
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
``trust_pickle=True``) and TensorBoard logs, with ``"fast"`` the engine's ``engine.json`` and
``checkpoint.safetensors``.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from lidar_nav_envs import plotting
from lidar_nav_envs._validation import check_integer, check_number, refuse_renamed
from lidar_nav_envs.agents import (
    EVALUATION_COLUMNS,
    REFERENCE_AGENTS,
    evaluate,
    evaluation_row,
    make_reference_agent,
    policy_agent,
)
from lidar_nav_envs.io import atomic_write, read_csv_rows, write_csv_rows, write_json
from lidar_nav_envs.progress import Bar, progress_bar
from lidar_nav_envs.run_folder import RunFolderError, holds_run, open_run_folder

Observation = Literal["latent", "range-encoder", "image-encoder", "ranges", "oracle"]
Engine = Literal["fast", "sb3"]
ENGINES: tuple[Engine, ...] = ("fast", "sb3")
OBSERVATIONS: tuple[Observation, ...] = (
    "latent",
    "range-encoder",
    "image-encoder",
    "ranges",
    "oracle",
)
RENAMED_OBSERVATIONS: dict[str, Observation] = {
    "raw": "range-encoder",
    "image": "image-encoder",
}
"""``observation`` values used before 0.1.0 -> their names; an old one is refused by name."""
END_TO_END_ENCODERS: dict[str, str] = {"range-encoder": "ranges", "image-encoder": "image"}
"""Observations whose untrained encoder TD3 trains end to end -> the input that encoder reads."""
BUDGET_FIELDS = ("total_steps",)
"""What a resumed run may change: it trains on to a new budget (or stops at a smaller one)."""
POLICY_WEIGHTS = "policy.safetensors"
"""A stable-baselines3 run's policy weights (safetensors), saved beside ``model.zip``."""


@dataclass(frozen=True)
class AgentConfig:
    """A TD3 training run.

    Attributes:
        env_id: a registered id (``SimpleRoom-v0``, ``ClutteredRoom-v0``).
        observation: one of :data:`OBSERVATIONS` (see the module docstring).
        encoder: the frozen encoder for ``"latent"`` (a bundled name or ``module:attribute``).
        encoder_precision: ``"auto"`` (default: bf16 where the CPU computes it natively, about
            4x faster encoding with AMX; fp32 elsewhere, where bf16 is emulated and slower),
            ``"bf16"`` or ``"fp32"``, for torch encoders; training and evaluation use the same.
        target_in_scan: ``False`` leaves the target pole out of every scan (the env option of
            the same name; it is still reached and rewarded): the *learned pole-blind control*,
            an agent that can only learn to explore the room. An encoder carries usable pole
            information only where its agent beats this control.
        goal_in_observation: add the target's position in the robot frame (the env option of
            the same name) beside the scan, image or latent; ignored with ``"oracle"`` (which
            holds it already). A deviation from the paper, whose agent sees the latent alone.
        latent_dim: features of the untrained encoder for ``"range-encoder"`` and
            ``"image-encoder"`` (default 16); with ``"latent"`` it must equal the encoder's
            latent size where given.
        total_steps: environment steps to train for.
        epoch_steps: environment steps between evaluations.
        eval_episodes, eval_seed: the evaluation episodes (episode ``i``: seed ``eval_seed + i``).
        num_envs: vector envs stepped together (their observations are encoded in one batch).
        seed: the agent's and the training envs' seed.
        learning_rate, batch_size, buffer_size, learning_starts, gamma: TD3's.
        gradient_steps: gradient updates after every vector step of ``num_envs`` env steps;
            the update-to-data ratio is ``gradient_steps / num_envs`` (default 4 / 8 = 0.5, with
            batch 128: the engine's wall-clock settings, see ``speed/rl_engine.py``; the paper
            fixes neither; earlier runs of ``lidar-nav train`` used 4 / 4 with batch 256, as
            their ``config.json`` records).
        action_noise: std of the Gaussian exploration noise in TD3's scaled action units
            (the action box +-2 m maps to +-1, so 0.6 is 1.2 m).
        net_arch: hidden layers of actor and critic.
        backend: the envs' lidar backend.
        engine: ``"fast"`` or ``"sb3"`` (see the module docstring); ``None`` (default): the
            fast engine, except for the end-to-end encoders, which only ``"sb3"`` trains. The
            resolved engine is what the config holds (and records).
    """

    env_id: str = "SimpleRoom-v0"
    observation: Observation = "latent"
    encoder: str | None = "range-vae-simple-k16-small-objects-x20"
    encoder_precision: str = "auto"
    target_in_scan: bool = True
    goal_in_observation: bool = False
    latent_dim: int | None = None
    total_steps: int = 30_000
    epoch_steps: int = 2_000
    eval_episodes: int = 20
    eval_seed: int = 10_000
    num_envs: int = 8
    seed: int = 0
    learning_rate: float = 1e-3
    batch_size: int = 128
    buffer_size: int = 200_000
    learning_starts: int = 1_000
    gamma: float = 0.99
    gradient_steps: int = 4
    action_noise: float = 0.6
    net_arch: tuple[int, ...] = (128, 128)
    backend: str = "analytic"
    engine: Engine | None = None

    def __post_init__(self) -> None:
        name = type(self).__name__
        refuse_renamed(f"{name}.observation", self.observation, RENAMED_OBSERVATIONS)
        if self.observation not in OBSERVATIONS:
            raise ValueError(
                f"{name}.observation must be one of {OBSERVATIONS}, got {self.observation!r}"
            )
        if self.observation == "latent" and not self.encoder:
            raise ValueError(
                f"{name}: observation 'latent' needs an encoder (a bundled name "
                "such as 'image-vae-simple-k16' or 'module:attribute')"
            )
        if self.env_id not in gym.registry:
            raise ValueError(
                f"{name}.env_id {self.env_id!r} is not registered; known ids "
                "include SimpleRoom-v0 and ClutteredRoom-v0"
            )
        if self.latent_dim is not None:
            check_integer(name, "latent_dim", self.latent_dim, low=1, high=4096)
        for field_name, low in (
            ("total_steps", 1),
            ("epoch_steps", 1),
            ("eval_episodes", 1),
            ("num_envs", 1),
            ("batch_size", 1),
            ("buffer_size", 1),
            ("learning_starts", 0),
            ("gradient_steps", 0),
            ("seed", 0),
            ("eval_seed", 0),
        ):
            check_integer(name, field_name, getattr(self, field_name), low=low, high=10**12)
        check_number(
            name, "learning_rate", self.learning_rate, low=0.0, high=1.0, low_inclusive=False
        )
        check_number(name, "gamma", self.gamma, low=0.0, high=1.0)
        if not isinstance(self.target_in_scan, bool):
            raise TypeError(f"{name}.target_in_scan must be a bool, got {self.target_in_scan!r}")
        check_number(name, "action_noise", self.action_noise, low=0.0, high=100.0)
        object.__setattr__(self, "net_arch", tuple(int(u) for u in self.net_arch))
        object.__setattr__(self, "engine", self._resolved_engine())

    def _resolved_engine(self) -> Engine:
        end_to_end = self.observation in END_TO_END_ENCODERS
        if self.engine is None:
            return "sb3" if end_to_end else "fast"
        if self.engine not in ENGINES:
            raise ValueError(
                f"{type(self).__name__}.engine must be one of {ENGINES} or None, got "
                f"{self.engine!r}"
            )
        if self.engine == "fast" and end_to_end:
            raise ValueError(
                f"the fast engine trains frozen encoders and plain observations; observation "
                f"{self.observation!r} trains its encoder end to end: use engine='sb3' "
                "(--engine sb3) or leave the engine unset"
            )
        return self.engine

    @property
    def utd_ratio(self) -> float:
        """Gradient updates per env step."""
        return self.gradient_steps / self.num_envs


class TrainingRunError(RunFolderError):
    """A run folder or argument does not fit the requested training (the message says how)."""


def run_identity(record: dict[str, Any]) -> dict[str, Any]:
    """A recorded :class:`AgentConfig` with the values of fields added since it was recorded."""
    return {
        # records made before the engines and gradient_steps were fields trained with SB3,
        # one update per env step
        "engine": "sb3",
        "gradient_steps": record.get("num_envs"),
        **record,
    }


def recorded_config(config: AgentConfig) -> dict[str, Any]:
    """``config`` as its run folder's ``config.json`` records it."""
    return json.loads(json.dumps(asdict(config)))


def holds_this_run(config: AgentConfig, run_dir: str | os.PathLike) -> bool:
    """Whether ``run_dir`` holds a run of exactly ``config`` (so it can be resumed)."""
    return holds_run(
        run_dir, recorded_config(config), identity=run_identity, may_change=BUDGET_FIELDS
    )


# -- environments -----------------------------------------------------------------------------


def _env_kwargs(config: AgentConfig) -> dict[str, Any]:
    """Env arguments of the setup (besides the observation)."""
    kwargs: dict[str, Any] = {"backend": config.backend}
    if config.observation != "oracle":
        kwargs["goal_in_observation"] = config.goal_in_observation
    if not config.target_in_scan:
        kwargs["target_in_scan"] = False
    return kwargs


def _base_observation(config: AgentConfig) -> str:
    """The observation wrapper applied inside each env (``latent`` is batched outside)."""
    return {
        "latent": "scan",
        "range-encoder": "scan",
        "image-encoder": "image",
        "ranges": "ranges",
        "oracle": "oracle",
    }[config.observation]


def make_env(
    config: AgentConfig, *, render_mode: str | None = None, encoder: Any = None
) -> gym.Env:
    """One env of the setup, latent observations included (evaluation, examples)."""
    if config.observation == "latent":
        return gym.make(
            config.env_id,
            observation="latent",
            encoder=encoder or config.encoder,
            render_mode=render_mode,
            **_env_kwargs(config),
        )
    return gym.make(
        config.env_id,
        observation=_base_observation(config),
        render_mode=render_mode,
        **_env_kwargs(config),
    )


def make_vec_env(config: AgentConfig, encoder: Any = None):
    """The SB3 vector env of the setup; latents are encoded for all sub-envs in one batch."""
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

    env_kwargs = {**_env_kwargs(config), "observation": _base_observation(config)}
    venv = sb3_make_vec_env(
        config.env_id, n_envs=config.num_envs, seed=config.seed, env_kwargs=env_kwargs
    )
    if config.observation == "latent":
        from lidar_nav_envs.sb3_adapters import VecLatentObservation

        venv = VecLatentObservation(
            venv, encoder=encoder or config.encoder, precision=config.encoder_precision
        )
    return venv


# -- policies ---------------------------------------------------------------------------------


def build_agent(
    config: AgentConfig, venv, *, tensorboard_log: str | None = None, device: str = "auto"
):
    """The SB3 TD3 agent for the setup (``device``: torch's; ``"auto"`` as SB3's)."""
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    policy_kwargs: dict[str, Any] = {"net_arch": list(config.net_arch)}
    policy = "MlpPolicy"
    if config.observation in END_TO_END_ENCODERS:
        from lidar_nav_envs.sb3_adapters import UntrainedEncoderExtractor

        lidar = venv.get_attr("lidar")[0]
        policy_kwargs.update(
            features_extractor_class=UntrainedEncoderExtractor,
            features_extractor_kwargs={
                "kind": END_TO_END_ENCODERS[config.observation],
                "latent_dim": config.latent_dim or 16,
                "num_beams": lidar.num_beams,
                "max_range": lidar.max_range,
            },
        )
    if isinstance(venv.observation_space, gym.spaces.Dict):
        policy = "MultiInputPolicy"
    noise = NormalActionNoise(mean=np.zeros(2), sigma=np.full(2, config.action_noise))
    return TD3(
        policy,
        venv,
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        gamma=config.gamma,
        train_freq=1,
        gradient_steps=config.gradient_steps,
        action_noise=noise,
        policy_kwargs=policy_kwargs,
        seed=config.seed,
        verbose=0,
        tensorboard_log=tensorboard_log,
        device=device,
    )


# -- the run ----------------------------------------------------------------------------------


def reference_evaluations(config: AgentConfig) -> dict[str, dict[str, Any]]:
    """The reference agents on the run's evaluation episodes (same seeds, same limit)."""
    env = gym.make(config.env_id, backend=config.backend)
    results = {}
    for name in REFERENCE_AGENTS:
        ev = evaluate(
            make_reference_agent(name, env),
            env,
            episodes=config.eval_episodes,
            seed=config.eval_seed,
            name=name,
        )
        results[name] = {
            "mean_reward": ev.mean_reward,
            "success_rate": ev.success_rate,
            "collision_rate": ev.collision_rate,
            "max_targets": ev.max_targets,
        }
    env.close()
    return results


def plot_learning_curve(
    run_dir: Path, rows: list[dict[str, Any]], references: dict[str, dict[str, Any]], title: str
) -> Path | None:
    """``learning_curve.png``: success rate over steps, with the reference agents' levels.

    Returns ``None`` (and draws nothing) without matplotlib.
    """
    if not plotting.plotting_available():
        return None
    steps = [int(r["steps"]) for r in rows]
    success = [float(r["success_rate"]) for r in rows]
    figure, axis = plotting.new_figure(figsize=(6.4, 4.0), dpi=120)
    axis.plot(steps, success, marker="o", label="TD3 (deterministic policy)")
    styles = {"random": ":", "pole-blind": "--", "scripted-oracle": "-."}
    for name, ref in references.items():
        axis.axhline(
            ref["success_rate"],
            linestyle=styles.get(name, "-"),
            color="gray",
            label=f"{name}: {ref['success_rate']:.2f}",
        )
    axis.set_xlabel("environment steps")
    axis.set_ylabel("success rate (20 seeded episodes)" if rows else "success rate")
    axis.set_ylim(-0.02, 1.02)
    axis.set_title(title)
    axis.legend(loc="best", fontsize=8)
    axis.grid(alpha=0.3)
    figure.tight_layout()
    return plotting.save_figure(run_dir / "learning_curve.png", figure)


@dataclass(frozen=True)
class RunResult:
    run_dir: Path
    steps: int
    final_success_rate: float
    final_mean_reward: float
    best_success_rate: float
    references: dict[str, dict[str, Any]]
    steps_per_second: float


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
    ``trust_pickle=True``, for runs you made yourself. The fast engine never needs it.
    """
    if config.engine == "fast":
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
    return _train_with_sb3(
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

    The fast engine trains the seeds together in one process (the engine's state in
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
            _train_with_sb3(
                c, f, resume=resume, progress=progress, device=device, trust_pickle=trust_pickle
            )
            for c, f in zip(configs, folders, strict=True)
        ]
    return _train_with_engine(configs, Path(run_dir), folders, resume, progress, device)


def _train_with_engine(
    configs: list[AgentConfig],
    run_dir: Path,
    folders: list[Path],
    resume: bool,
    progress: bool,
    device: str,
) -> list[RunResult]:
    """The fast engine on the seeds of ``configs`` (one setup); see :func:`train_agents`."""
    from lidar_nav_envs._runtime import resolve_device
    from lidar_nav_envs.td3 import EngineRunError, Schedule, TD3Config, train_seeds

    config = configs[0]
    for c, folder in zip(configs, folders, strict=True):
        open_run_folder(
            folder,
            recorded_config(c),
            resume=resume,
            identity=run_identity,
            may_change=BUDGET_FIELDS,
            error=TrainingRunError,
        )
    references = _reference_levels(config, folders[0])
    for folder in folders[1:]:
        if not (folder / "references.json").exists():
            write_json(folder / "references.json", references)
    folder_of = {c.seed: f for c, f in zip(configs, folders, strict=True)}
    title = _curve_title(config)

    def on_evaluation(seed: int, rows: list[dict[str, Any]]) -> None:
        plot_learning_curve(folder_of[seed], rows, references, title)

    setup = {k: v for k, v in recorded_config(config).items() if k != "seed"}
    try:
        engine = train_seeds(
            lambda: _scan_env(config),
            run_dir,
            seeds=[c.seed for c in configs],
            td3=_shared_fields(TD3Config, config),
            schedule=_shared_fields(Schedule, config),
            encoder=_frozen_encoder(config),
            encoder_precision=config.encoder_precision,
            resume=resume,
            device=resolve_device(device),
            progress=progress,
            description={"agent": setup},
            seed_folders=folders,
            on_evaluation=on_evaluation,
        )
    except EngineRunError as error:
        raise TrainingRunError(str(error)) from error
    results = []
    for folder in folders:
        rows = read_csv_rows(folder / "evaluations.csv")
        results.append(
            RunResult(
                run_dir=folder,
                steps=engine.steps,
                final_success_rate=float(rows[-1]["success_rate"]),
                final_mean_reward=float(rows[-1]["mean_reward"]),
                best_success_rate=max(float(r["success_rate"]) for r in rows),
                references=references,
                steps_per_second=engine.steps_per_second,
            )
        )
    return results


def _shared_fields(cls: type, config: AgentConfig) -> Any:
    """A ``cls`` (the engine's TD3Config or Schedule) holding ``config``'s values of the fields
    both have; its own defaults for the rest."""
    names = {f.name for f in fields(cls)} & {f.name for f in fields(AgentConfig)}
    return cls(**{name: getattr(config, name) for name in names})


def _scan_env(config: AgentConfig) -> gym.Env:
    """One env of the setup as the fast engine steps it (latents are encoded by the engine)."""
    return gym.make(config.env_id, observation=_base_observation(config), **_env_kwargs(config))


def _train_with_sb3(
    config: AgentConfig,
    run_dir: str | os.PathLike,
    *,
    resume: bool,
    progress: bool,
    device: str,
    trust_pickle: bool,
) -> RunResult:
    """Train (or resume) one seed with stable-baselines3's TD3."""
    from lidar_nav_envs._runtime import resolve_device

    run_dir = open_run_folder(
        run_dir,
        recorded_config(config),
        resume=resume,
        identity=run_identity,
        may_change=BUDGET_FIELDS,
        error=TrainingRunError,
    )
    encoder = _frozen_encoder(config)
    venv = make_vec_env(config, encoder)
    eval_env = make_env(replace(config, num_envs=1), encoder=encoder)
    try:
        references = _reference_levels(config, run_dir)
        model = _load_or_build_agent(
            config,
            venv,
            run_dir,
            resume=resume,
            device=resolve_device(device),
            trust_pickle=trust_pickle,
        )
        session = _TrainingSession(
            config=config,
            run_dir=run_dir,
            model=model,
            eval_env=eval_env,
            references=references,
            rows=read_csv_rows(run_dir / "evaluations.csv") if resume else [],
        )
        session.run(resume=resume, progress=progress)
    finally:
        venv.close()
        eval_env.close()
    return session.result()


def _frozen_encoder(config: AgentConfig) -> Any:
    """The setup's frozen encoder (``"latent"``), checked against the setup; else ``None``."""
    if config.observation != "latent":
        return None
    from lidar_nav_envs.encoders import resolve_encoder

    encoder = resolve_encoder(config.encoder, precision=config.encoder_precision)
    _check_encoder_fits(config, encoder)
    return encoder


def _reference_levels(config: AgentConfig, run_dir: Path) -> dict[str, dict[str, Any]]:
    """The reference agents' evaluations, computed once per run folder (``references.json``)."""
    path = run_dir / "references.json"
    if path.exists():
        return json.loads(path.read_text())
    references = reference_evaluations(config)
    write_json(path, references)
    return references


def _load_or_build_agent(
    config: AgentConfig, venv, run_dir: Path, *, resume: bool, device: str, trust_pickle: bool
):
    """The run's saved agent and replay buffer when resuming one, else a new agent; logging set."""
    from stable_baselines3 import TD3
    from stable_baselines3.common.logger import configure

    model_path, buffer_path = run_dir / "model.zip", run_dir / "replay_buffer.pkl"
    if resume and model_path.exists():
        if not trust_pickle:
            raise TrainingRunError(
                f"resuming {run_dir} loads stable-baselines3's model.zip and replay_buffer.pkl, "
                "which unpickle and could run code: pass trust_pickle=True (--trust-pickle) "
                "for a run you made yourself"
            )
        model = TD3.load(model_path, env=venv, device=device)
        if buffer_path.exists():
            model.load_replay_buffer(buffer_path)
    else:
        model = build_agent(config, venv, device=device)
    outputs = ["csv", "tensorboard"] if _tensorboard_available() else ["csv"]
    model.set_logger(configure(str(run_dir / "logs"), outputs))
    return model


def load_agent_encoder(run_dir: str | os.PathLike, *, initial: bool = False):
    """The encoder that an end-to-end agent (``range-encoder`` / ``image-encoder``) learned.

    Rebuilds the agent from the run folder's ``config.json``, loads the policy's weights from
    its ``policy.safetensors`` (nothing is unpickled) and returns the actor's encoder as an
    :class:`~lidar_nav_envs.sb3_adapters.AgentEncoder` in eval mode on the CPU, named
    ``<setup>/<seed folder>`` after the folder (e.g. ``no-pretraining/seed-0``), so that
    ``lidar-nav bench-encoders`` can ask whether it carries the pole.

    ``initial=True``: the encoder that run *started* from instead, rebuilt from its config (the
    agent's seed fixes its initial weights; no ``model.zip`` needed), named ``.../initial``:
    the untrained reference that tells what TD3's training added.

    Raises:
        TrainingRunError: the folder holds no such run (the message says what it holds).
    """
    folder = Path(run_dir)
    config_path, model_path = folder / "config.json", folder / "model.zip"
    if not config_path.is_file():
        raise TrainingRunError(f"{folder} is not an agent's run folder: it has no config.json")
    try:
        record = run_identity(json.loads(config_path.read_text()))
    except (json.JSONDecodeError, AttributeError) as error:
        raise TrainingRunError(f"{config_path} is not a run record: {error}") from error
    observation = record.get("observation")
    if observation is None:
        raise TrainingRunError(
            f"{folder} is not an agent's run folder: its config.json records no observation (a "
            "VAE training run? `lidar-nav export-vae` makes a model of it to benchmark)"
        )
    if observation not in END_TO_END_ENCODERS:
        frozen = f" (its encoder is {record.get('encoder')!r})" if observation == "latent" else ""
        raise TrainingRunError(
            f"{folder} holds an agent on the {observation!r} observation{frozen}: only agents "
            f"that trained their own encoder ({', '.join(END_TO_END_ENCODERS)}) have one to load"
        )
    weights_path = folder / POLICY_WEIGHTS
    if not initial and not weights_path.is_file():
        raise TrainingRunError(
            f"{folder} has no {POLICY_WEIGHTS}"
            + (
                " (only stable-baselines3's model.zip, which unpickles; it is not loaded)"
                if model_path.is_file()
                else " yet: the agent saves it after its first epoch"
            )
        )
    from lidar_nav_envs.sb3_adapters import AgentEncoder

    known = {f.name for f in fields(AgentConfig)}
    config = AgentConfig(**{k: v for k, v in record.items() if k in known})
    # a small replay buffer: allocated from numpy, it leaves torch's initial weights alone
    config = replace(config, buffer_size=min(config.buffer_size, 1_000))
    venv = make_vec_env(config)
    try:
        model = build_agent(config, venv, device="cpu")
    finally:
        venv.close()
    name = f"{folder.parent.name}/{folder.name}"
    if initial:
        metadata = {"name": f"{name}/initial", "run_dir": str(folder), "steps": 0}
    else:
        _load_policy_weights(model.policy, weights_path)
        evaluations = read_csv_rows(folder / "evaluations.csv")
        steps = int(float(evaluations[-1]["steps"])) if evaluations else None
        metadata = {"name": name, "run_dir": str(folder), "steps": steps}
    return AgentEncoder(model.actor.features_extractor.vae, metadata).eval()


def _save_policy_weights(policy, path: Path) -> None:
    """The policy's parameters and buffers (actor, critics and their targets) as safetensors."""
    from safetensors.torch import save

    tensors = {k: v.detach().cpu().contiguous().clone() for k, v in policy.state_dict().items()}
    with atomic_write(path) as handle:
        handle.write(save(tensors))


def _load_policy_weights(policy, path: Path) -> None:
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    try:
        state = load_file(path)
    except (SafetensorError, OSError) as error:
        raise TrainingRunError(f"{path} is not a safetensors file: {error}") from error
    try:
        policy.load_state_dict(state)
    except RuntimeError as error:
        first = str(error).strip().splitlines()[0]
        raise TrainingRunError(f"{path} does not fit the run's policy: {first}") from error


def _curve_title(config: AgentConfig) -> str:
    """The learning curve's title: env, observation, encoder, goal."""
    return (
        f"{config.env_id}, {config.observation}"
        + (f" ({config.encoder})" if config.observation == "latent" else "")
        + (" + goal" if config.goal_in_observation and config.observation != "oracle" else "")
    )


@dataclass
class _TrainingSession:
    """One session of a run: learn, evaluate at every epoch end, save, plot (mutable state)."""

    config: AgentConfig
    run_dir: Path
    model: Any
    eval_env: gym.Env
    references: dict[str, dict[str, Any]]
    rows: list[dict[str, Any]]
    bar: Bar | None = None
    started_at: float = field(default_factory=time.perf_counter)
    started_steps: int = 0

    def run(self, *, resume: bool, progress: bool) -> None:
        """Learn up to the budget, then evaluate the last steps if no epoch end covered them."""
        from lidar_nav_envs.sb3_adapters import StepCallback

        self.started_steps = int(self.model.num_timesteps)
        self.started_at = time.perf_counter()
        if progress:
            self.bar = progress_bar(
                self.config.total_steps,
                initial=self.started_steps,
                description="train TD3",
                unit="step",
            )
        try:
            remaining = self.config.total_steps - self.started_steps
            if remaining > 0:
                self.model.learn(
                    remaining,
                    callback=StepCallback(self.on_step),
                    reset_num_timesteps=not resume,
                    progress_bar=False,
                )
            if not self.rows or int(self.rows[-1]["steps"]) < self.model.num_timesteps:
                self.evaluate()
        finally:
            if self.bar is not None:
                self.bar.close()

    def on_step(self, steps: int) -> bool:
        """After every vector step: advance the bar; evaluate when an epoch has ended."""
        if self.bar is not None:
            self.bar.update(steps - self.bar.n)
        if steps // self.config.epoch_steps > len(self.rows):
            self.evaluate()
        return True

    def steps_per_second(self) -> float:
        elapsed = time.perf_counter() - self.started_at
        return (self.model.num_timesteps - self.started_steps) / max(elapsed, 1e-9)

    def evaluate(self) -> None:
        """Play the evaluation episodes, log them, save the agent and buffer, redraw the curve."""
        config, model = self.config, self.model
        ev = evaluate(
            policy_agent(model), self.eval_env, episodes=config.eval_episodes, seed=config.eval_seed
        )
        self.rows.append(
            evaluation_row(
                epoch=len(self.rows) + 1,
                steps=int(model.num_timesteps),
                mean_reward=ev.mean_reward,
                success_rate=ev.success_rate,
                collision_rate=ev.collision_rate,
                wall_seconds=time.perf_counter() - self.started_at,
                steps_per_second=self.steps_per_second(),
            )
        )
        model.logger.record("eval/mean_reward", ev.mean_reward)
        model.logger.record("eval/success_rate", ev.success_rate)
        model.logger.dump(model.num_timesteps)
        write_csv_rows(self.run_dir / "evaluations.csv", self.rows, EVALUATION_COLUMNS)
        _save_policy_weights(model.policy, self.run_dir / POLICY_WEIGHTS)
        with atomic_write(self.run_dir / "model.zip") as handle:  # a kill mid-save keeps the last
            model.save(handle)
        with atomic_write(self.run_dir / "replay_buffer.pkl") as handle:
            model.save_replay_buffer(handle)
        plot_learning_curve(self.run_dir, self.rows, self.references, _curve_title(config))
        if self.bar is not None:
            self.bar.set_postfix(success=f"{ev.success_rate:.2f}", reward=f"{ev.mean_reward:+.2f}")

    def result(self) -> RunResult:
        rows = self.rows
        return RunResult(
            run_dir=self.run_dir,
            steps=int(self.model.num_timesteps),
            final_success_rate=float(rows[-1]["success_rate"]),
            final_mean_reward=float(rows[-1]["mean_reward"]),
            best_success_rate=max(float(r["success_rate"]) for r in rows),
            references=self.references,
            steps_per_second=self.steps_per_second(),
        )


def _check_encoder_fits(config: AgentConfig, encoder: Any) -> None:
    if config.latent_dim is not None and config.latent_dim != encoder.latent_dim:
        raise TrainingRunError(
            f"latent_dim={config.latent_dim} disagrees with encoder {config.encoder!r}, whose "
            f"latent has {encoder.latent_dim} dimensions"
        )
    meta = getattr(encoder, "metadata", None) or getattr(
        getattr(encoder, "module", None), "metadata", None
    )
    if meta and meta.get("dataset", {}).get("env_id") not in (None, config.env_id):
        raise TrainingRunError(
            f"encoder {config.encoder!r} was trained on {meta['dataset']['env_id']} scans, not "
            f"{config.env_id}; pick a matching encoder (lidar_nav_envs.pretrained.list_models())"
        )


def _tensorboard_available() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def summarize(result: RunResult) -> str:
    """A few lines for the terminal: the agent beside the reference agents."""
    refs = result.references

    def rate(name: str) -> float:
        return float(refs.get(name, {}).get("success_rate", math.nan))

    blind, oracle = rate("pole-blind"), rate("scripted-oracle")
    limit = refs.get("pole-blind", {}).get("max_targets", "?")
    relative = (
        (result.final_success_rate - blind) / (oracle - blind) if oracle > blind else math.nan
    )
    return (
        f"after {result.steps} steps: success {result.final_success_rate:.2f} "
        f"(best {result.best_success_rate:.2f}), mean reward {result.final_mean_reward:+.2f}\n"
        f"reference agents on the same seeded {limit}-target episodes: random "
        f"{rate('random'):.2f}, pole-blind {blind:.2f}, scripted oracle {oracle:.2f}; "
        f"(success - pole-blind) / (oracle - pole-blind) = {relative:.2f}\n"
        f"{result.steps_per_second:.0f} env steps/s; run in {result.run_dir}"
    )
