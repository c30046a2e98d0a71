"""The stable-baselines3 path: building SB3's TD3 for a setup, training one seed with it
(evaluating at every epoch end), the policy's weights in ``policy.safetensors``, and loading the
encoder an end-to-end agent learned (:func:`load_agent_encoder`).

stable-baselines3 and torch are imported only inside the functions that use them.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from lidar_nav_envs._runtime import torch_threads_set
from lidar_nav_envs.agents import policy_agent
from lidar_nav_envs.episodes import EVALUATION_COLUMNS, evaluate, evaluation_row
from lidar_nav_envs.global_rngs import global_rngs_kept
from lidar_nav_envs.io import atomic_write, read_csv_rows, write_csv_rows
from lidar_nav_envs.progress import Bar, progress_bar
from lidar_nav_envs.rl.config import (
    END_TO_END_ENCODERS,
    AgentConfig,
    TrainingRunError,
    open_run,
    read_agent_config,
)
from lidar_nav_envs.rl.engine import shared_fields
from lidar_nav_envs.rl.envs import frozen_encoder, make_env, make_vec_env
from lidar_nav_envs.rl.runs import RunResult, reference_levels, run_result, update_learning_curve
from lidar_nav_envs.td3.config import Schedule

POLICY_WEIGHTS = "policy.safetensors"
"""A stable-baselines3 run's policy weights (safetensors), saved beside ``model.zip``."""


def build_agent(
    config: AgentConfig, venv, *, tensorboard_log: str | None = None, device: str = "auto"
):
    """The SB3 TD3 agent for the setup (``device``: torch's; ``"auto"`` as SB3's).

    stable-baselines3 seeds the global generators (Python's, numpy's, torch's) with
    ``config.seed`` here, and training draws from them; wrap the agent's life in
    :func:`global_rngs_kept` to leave the caller's as they were (the package's callers do).
    """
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
            # The extractor maps the 0/255 image to the VAE's 0/1 itself; SB3 dividing by 255
            # before it, as it does for image spaces by default, would feed it 0/(1/255).
            normalize_images=False,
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


def train_with_sb3(
    config: AgentConfig,
    run_dir: str | os.PathLike,
    *,
    resume: bool,
    progress: bool,
    device: str,
    trust_pickle: bool,
) -> RunResult:
    """Train (or resume) one seed with stable-baselines3's TD3 on ``config.torch_threads``
    torch threads (the thread count and the global generators, which stable-baselines3 seeds
    and draws from, are the caller's again afterwards)."""
    with global_rngs_kept(), torch_threads_set(config.torch_threads):
        return _train_with_sb3(
            config,
            run_dir,
            resume=resume,
            progress=progress,
            device=device,
            trust_pickle=trust_pickle,
        )


def _train_with_sb3(
    config: AgentConfig,
    run_dir: str | os.PathLike,
    *,
    resume: bool,
    progress: bool,
    device: str,
    trust_pickle: bool,
) -> RunResult:
    from lidar_nav_envs._runtime import resolve_device

    run_dir = open_run(config, run_dir, resume=resume)
    encoder = frozen_encoder(config)
    venv = make_vec_env(config, encoder)
    eval_env = make_env(replace(config, num_envs=1), encoder=encoder)
    try:
        references = reference_levels(config, run_dir)
        model = _load_or_build_agent(
            config,
            venv,
            run_dir,
            resume=resume,
            device=resolve_device(device),
            trust_pickle=trust_pickle,
        )
        session = _SB3Training(
            config=config,
            run_dir=run_dir,
            model=model,
            eval_env=eval_env,
            references=references,
            rows=_schedule(config).resumed_evaluations(
                read_csv_rows(run_dir / "evaluations.csv"), int(model.num_timesteps)
            )
            if resume
            else [],
        )
        session.run(resume=resume, progress=progress)
    finally:
        venv.close()
        eval_env.close()
    return session.result()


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


@dataclass
class _SB3Training:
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
    last_steps: int = 0

    def run(self, *, resume: bool, progress: bool) -> None:
        """Learn up to the budget, then evaluate the last steps if no epoch end covered them."""
        from lidar_nav_envs.sb3_adapters import StepCallback

        self.started_steps = self.last_steps = int(self.model.num_timesteps)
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
        before, self.last_steps = self.last_steps, steps
        if _schedule(self.config).epoch_ends(before, steps):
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
        update_learning_curve(config, self.run_dir, self.rows, self.references)
        if self.bar is not None:
            self.bar.set_postfix(success=f"{ev.success_rate:.2f}", reward=f"{ev.mean_reward:+.2f}")

    def result(self) -> RunResult:
        return run_result(
            self.run_dir,
            self.rows,
            steps=int(self.model.num_timesteps),
            references=self.references,
            steps_per_second=self.steps_per_second(),
        )


def _schedule(config: AgentConfig) -> Schedule:
    """The run's budget and evaluations as the batched engine's :class:`Schedule` (one rule for
    where both engines evaluate)."""
    return shared_fields(Schedule, config)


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
    config = read_agent_config(folder)
    if config.observation not in END_TO_END_ENCODERS:
        frozen = f" (its encoder is {config.encoder!r})" if config.observation == "latent" else ""
        raise TrainingRunError(
            f"{folder} holds an agent on the {config.observation!r} observation{frozen}: only "
            f"agents that trained their own encoder ({', '.join(END_TO_END_ENCODERS)}) have one "
            "to load"
        )
    from lidar_nav_envs.sb3_adapters import AgentEncoder

    name = f"{folder.parent.name}/{folder.name}"
    if initial:
        model = rebuilt_agent(config)
        metadata = {"name": f"{name}/initial", "run_dir": str(folder), "steps": 0}
    else:
        model = rebuilt_agent(config, policy_weights(folder))
        metadata = {"name": name, "run_dir": str(folder), "steps": trained_steps(folder)}
    return AgentEncoder(model.actor.features_extractor.vae, metadata).eval()


def policy_weights(run_dir: Path) -> Path:
    """The run folder's ``policy.safetensors``; a one-line error where it has none (yet)."""
    path = run_dir / POLICY_WEIGHTS
    if not path.is_file():
        raise TrainingRunError(
            f"{run_dir} has no {POLICY_WEIGHTS}"
            + (
                " (only stable-baselines3's model.zip, which unpickles; it is not loaded)"
                if (run_dir / "model.zip").is_file()
                else " yet: the agent saves it after its first epoch"
            )
        )
    return path


def trained_steps(run_dir: Path) -> int | None:
    """Env steps at the run's last evaluation (``evaluations.csv``), ``None`` before any."""
    evaluations = read_csv_rows(run_dir / "evaluations.csv")
    return int(float(evaluations[-1]["steps"])) if evaluations else None


def rebuilt_agent(config: AgentConfig, weights: Path | None = None, *, encoder: Any = None):
    """stable-baselines3's TD3 of ``config`` on the CPU, its policy's weights read from
    ``weights`` (a ``policy.safetensors``; ``None``: the initial weights that ``config.seed``
    fixes). Nothing is unpickled. ``encoder``: the setup's frozen encoder, where resolved.
    The caller's global generators are left as they were."""
    # a small replay buffer: allocated from numpy, it leaves torch's initial weights alone
    config = replace(config, buffer_size=min(config.buffer_size, 1_000))
    venv = make_vec_env(config, encoder)
    try:
        with global_rngs_kept():
            model = build_agent(config, venv, device="cpu")
    finally:
        venv.close()
    if weights is not None:
        _load_policy_weights(model.policy, weights)
    return model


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


def _tensorboard_available() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True
