"""Training TD3 agents with stable-baselines3, as in the paper, with readable evaluations.

Setups (``observation=``):

- ``"latent"``: a frozen encoder's posterior mean (a bundled name, ``module:attribute`` or an
  object); all sub-envs are encoded in one batch per step (:class:`VecLatentObservation`).
- ``"raw"``: the paper's "no pretrained autoencoder" agent: the scan goes into an *untrained*
  encoder of the raw-range VAE's architecture, trained end to end by TD3 as the policy's
  features extractor.
- ``"image"``: the same with the image VAE's encoder on the occupancy image (slow on a CPU).
- ``"oracle"``: privileged state (:class:`~lidar_nav_envs.wrappers.OracleObservation`), the
  ceiling for any encoder at the same budget.
- ``"ranges"``: normalised ranges straight into the MLP.

Actor and critic are two dense layers of 128 units (the paper). An *epoch* is
``epoch_steps`` environment steps (default 2,000, summed over the vector envs); after every
epoch the deterministic policy plays ``eval_episodes`` episodes of a separate env whose episode
``i`` is reset with ``eval_seed + i``, and the mean reward and success rate are logged (CSV,
TensorBoard when installed, the progress bar). The reference agents (random, pole-blind,
scripted oracle) play the same episodes once per run.

A run folder holds ``config.json``, ``evaluations.csv``, ``references.json``,
``learning_curve.png``, ``model.zip`` and ``replay_buffer.pkl`` (stable-baselines3's own formats,
which use pickle: resume only runs you made yourself), and TensorBoard logs.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.agents import REFERENCE_AGENTS, evaluate, make_reference_agent, policy_agent
from lidar_nav_envs.io import (
    atomic_write,
    read_csv_rows,
    write_csv_rows,
    write_figure,
    write_json,
)

Observation = Literal["latent", "raw", "image", "oracle", "ranges"]
OBSERVATIONS: tuple[Observation, ...] = ("latent", "raw", "image", "oracle", "ranges")
EVALUATION_COLUMNS = (
    "epoch",
    "steps",
    "mean_reward",
    "success_rate",
    "collision_rate",
    "wall_seconds",
    "steps_per_second",
)


@dataclass(frozen=True)
class AgentConfig:
    """A TD3 training run.

    Attributes:
        env_id: a registered id (``SimpleRoom-v0``, ``ClutteredRoom-v0``).
        observation: one of :data:`OBSERVATIONS` (see the module docstring).
        encoder: the frozen encoder for ``"latent"`` (a bundled name or ``module:attribute``).
        encoder_precision: ``"bf16"`` (default: about 4x faster encoding on CPUs with AMX) or
            ``"fp32"``, for torch encoders; training and evaluation use the same.
        goal_in_observation: add the target's position in the robot frame (the env option of
            the same name) beside the scan, image or latent; ignored with ``"oracle"`` (which
            holds it already).
        latent_dim: features of the untrained encoder for ``"raw"`` and ``"image"`` (default
            16); with ``"latent"`` it must equal the encoder's latent size where given.
        total_steps: environment steps to train for.
        epoch_steps: environment steps between evaluations.
        eval_episodes, eval_seed: the evaluation episodes (episode ``i``: seed ``eval_seed + i``).
        num_envs: vector envs stepped together (their observations are encoded in one batch).
        seed: the agent's and the training envs' seed.
        learning_rate, batch_size, buffer_size, learning_starts, gamma: TD3's.
        action_noise: std of the Gaussian exploration noise, metres (the action box is +-2 m).
        net_arch: hidden layers of actor and critic.
        backend: the envs' lidar backend.
    """

    env_id: str = "SimpleRoom-v0"
    observation: Observation = "latent"
    encoder: str | None = "image-vae-simple-k16"
    encoder_precision: str = "bf16"
    goal_in_observation: bool = False
    latent_dim: int | None = None
    total_steps: int = 30_000
    epoch_steps: int = 2_000
    eval_episodes: int = 20
    eval_seed: int = 10_000
    num_envs: int = 4
    seed: int = 0
    learning_rate: float = 1e-3
    batch_size: int = 256
    buffer_size: int = 200_000
    learning_starts: int = 1_000
    gamma: float = 0.99
    action_noise: float = 0.6
    net_arch: tuple[int, ...] = (128, 128)
    backend: str = "analytic"

    def __post_init__(self) -> None:
        name = type(self).__name__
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
            ("seed", 0),
            ("eval_seed", 0),
        ):
            check_integer(name, field_name, getattr(self, field_name), low=low, high=10**12)
        check_number(
            name, "learning_rate", self.learning_rate, low=0.0, high=1.0, low_inclusive=False
        )
        check_number(name, "gamma", self.gamma, low=0.0, high=1.0)
        check_number(name, "action_noise", self.action_noise, low=0.0, high=100.0)
        object.__setattr__(self, "net_arch", tuple(int(u) for u in self.net_arch))


class TrainingRunError(ValueError):
    """A run folder or argument does not fit the requested training (the message says how)."""


# -- environments -----------------------------------------------------------------------------


def _env_kwargs(config: AgentConfig) -> dict[str, Any]:
    """Env arguments of the setup (besides the observation)."""
    kwargs: dict[str, Any] = {"backend": config.backend}
    if config.observation != "oracle":
        kwargs["goal_in_observation"] = config.goal_in_observation
    return kwargs


def _base_observation(config: AgentConfig) -> str:
    """The observation wrapper applied inside each env (``latent`` is batched outside)."""
    return {
        "latent": "scan",
        "raw": "scan",
        "image": "image",
        "oracle": "oracle",
        "ranges": "ranges",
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
        venv = VecLatentObservation(
            venv, encoder=encoder or config.encoder, precision=config.encoder_precision
        )
    return venv


def _vec_env_wrapper():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    return VecEnvWrapper


class VecLatentObservation(_vec_env_wrapper()):
    """An SB3 vector env of scans (or ``Dict(scan, goal)``) -> encoder latents, one batch per
    step (terminal observations included).

    Args:
        venv: the SB3 vector env.
        encoder: as :class:`~lidar_nav_envs.wrappers.LatentObservation`.
        output: ``"mean"`` (default), ``"sample"`` or ``"mean_std"``.
        precision: ``"fp32"`` or ``"bf16"`` for torch encoders.
    """

    def __init__(
        self, venv, *, encoder: Any, output: str = "mean", precision: str = "fp32", seed: int = 0
    ) -> None:
        from gymnasium import spaces

        from lidar_nav_envs.wrappers import LatentPipeline
        from lidar_nav_envs.wrappers._scan import split_scan_space

        _, others = split_scan_space(venv.observation_space, type(self).__name__)
        self._is_dict = isinstance(venv.observation_space, spaces.Dict)
        lidar = venv.get_attr("lidar")[0]
        self.pipeline = LatentPipeline(encoder, lidar, output, precision)
        space = (
            spaces.Dict({"latent": self.pipeline.space, **others})
            if self._is_dict
            else self.pipeline.space
        )
        super().__init__(venv, observation_space=space)
        self._rng = np.random.default_rng(seed)

    def _encode(self, observations):
        if not self._is_dict:
            return self.pipeline(observations, self._rng)
        out = {k: v for k, v in observations.items() if k != "scan"}
        out["latent"] = self.pipeline(observations["scan"], self._rng)
        return out

    def reset(self):
        return self._encode(self.venv.reset())

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        finished = [i for i, info in enumerate(infos) if "terminal_observation" in info]
        if finished:
            terminal = [infos[i]["terminal_observation"] for i in finished]
            if self._is_dict:
                batch = {key: np.stack([t[key] for t in terminal]) for key in terminal[0]}
                encoded = self._encode(batch)
                for j, i in enumerate(finished):
                    infos[i]["terminal_observation"] = {k: v[j] for k, v in encoded.items()}
            else:
                encoded = self._encode(np.stack(terminal))
                for j, i in enumerate(finished):
                    infos[i]["terminal_observation"] = encoded[j]
        return self._encode(observations), rewards, dones, infos


# -- policies ---------------------------------------------------------------------------------


def _untrained_encoder_extractor():
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class UntrainedEncoderExtractor(BaseFeaturesExtractor):
        """The posterior mean of an untrained VAE encoder, trained end to end by TD3."""

        def __init__(
            self,
            observation_space,
            kind: str,
            latent_dim: int,
            num_beams: int = 1080,
            max_range: float = 10.0,
        ) -> None:
            # With goal_in_observation the space is Dict(scan | image, goal): the goal is
            # appended to the encoder's output.
            self.input_key = None
            goal_dim = 0
            if isinstance(observation_space, gym.spaces.Dict):
                self.input_key = "image" if kind == "image" else "scan"
                goal_dim = int(np.prod(observation_space["goal"].shape))
            super().__init__(observation_space, features_dim=latent_dim + goal_dim)
            from lidar_nav_envs.models import ImageVAE, RangeVAE

            self.kind = kind
            if kind == "raw":
                self.vae = RangeVAE(latent_dim=latent_dim, num_beams=num_beams, max_range=max_range)
            else:
                self.vae = ImageVAE(latent_dim=latent_dim)
            self.vae.decoder = torch.nn.Identity()  # only the encoder is used

        def forward(self, observations):
            goal = None
            if self.input_key is not None:
                goal = observations["goal"].flatten(1)
                observations = observations[self.input_key]
            if self.kind == "image":
                observations = observations / 255.0  # uint8 image -> {0, 1}
            mean, _ = self.vae.encode(observations)
            return mean if goal is None else torch.cat([mean, goal.to(mean.dtype)], dim=1)

    return UntrainedEncoderExtractor


def build_agent(config: AgentConfig, venv, *, tensorboard_log: str | None = None):
    """The SB3 TD3 agent for the setup."""
    from stable_baselines3 import TD3
    from stable_baselines3.common.noise import NormalActionNoise

    policy_kwargs: dict[str, Any] = {"net_arch": list(config.net_arch)}
    policy = "MlpPolicy"
    if config.observation in ("raw", "image"):
        lidar = venv.get_attr("lidar")[0]
        policy_kwargs.update(
            features_extractor_class=_untrained_encoder_extractor(),
            features_extractor_kwargs={
                "kind": config.observation,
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
        gradient_steps=config.num_envs,
        action_noise=noise,
        policy_kwargs=policy_kwargs,
        seed=config.seed,
        verbose=0,
        tensorboard_log=tensorboard_log,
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
    """``learning_curve.png``: success rate over steps, with the reference agents' levels."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    steps = [int(r["steps"]) for r in rows]
    success = [float(r["success_rate"]) for r in rows]
    figure, axis = plt.subplots(figsize=(6.4, 4.0), dpi=120)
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
    path = run_dir / "learning_curve.png"
    write_figure(path, figure)
    return path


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
    config: AgentConfig, run_dir: str | os.PathLike, *, resume: bool = False, progress: bool = True
) -> RunResult:
    """Train (or resume) a TD3 agent, evaluating after every epoch; returns the final figures."""
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import configure

    run_dir = Path(run_dir)
    config_path = run_dir / "config.json"
    recorded = json.loads(json.dumps(asdict(config)))
    if resume:
        if not config_path.exists():
            raise TrainingRunError(f"nothing to resume in {run_dir}: no config.json")
        if json.loads(config_path.read_text()) != recorded:
            raise TrainingRunError(f"{run_dir} holds a run with another configuration")
    elif run_dir.exists() and any(run_dir.iterdir()):
        raise TrainingRunError(
            f"{run_dir} is not empty: pass resume=True (--resume) to continue "
            "that run, or choose a new folder"
        )
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json(config_path, recorded)

    encoder = None
    if config.observation == "latent":
        from lidar_nav_envs.encoders import resolve_encoder

        encoder = resolve_encoder(config.encoder, precision=config.encoder_precision)
        _check_encoder_fits(config, encoder)
    venv = make_vec_env(config, encoder)
    eval_config = replace(config, num_envs=1)
    eval_env = make_env(eval_config, encoder=encoder)
    references_path = run_dir / "references.json"
    if references_path.exists():
        references = json.loads(references_path.read_text())
    else:
        references = reference_evaluations(config)
        write_json(references_path, references)

    tensorboard = _tensorboard_available()
    model_path = run_dir / "model.zip"
    buffer_path = run_dir / "replay_buffer.pkl"
    if resume and model_path.exists():
        model = TD3.load(model_path, env=venv)
        if buffer_path.exists():
            model.load_replay_buffer(buffer_path)
    else:
        model = build_agent(config, venv)
    model.set_logger(
        configure(str(run_dir / "logs"), ["csv", "tensorboard"] if tensorboard else ["csv"])
    )
    rows = read_csv_rows(run_dir / "evaluations.csv") if resume else []
    done = int(model.num_timesteps)
    evaluation_path = run_dir / "evaluations.csv"
    bar = _bar(config.total_steps, done) if progress else None
    title = (
        f"{config.env_id}, {config.observation}"
        + (f" ({config.encoder})" if config.observation == "latent" else "")
        + (" + goal" if config.goal_in_observation and config.observation != "oracle" else "")
    )
    started = [time.perf_counter(), done]

    def evaluate_now() -> None:
        ev = evaluate(
            policy_agent(model), eval_env, episodes=config.eval_episodes, seed=config.eval_seed
        )
        elapsed = time.perf_counter() - started[0]
        rate = (model.num_timesteps - started[1]) / max(elapsed, 1e-9)
        rows.append(
            {
                "epoch": len(rows) + 1,
                "steps": int(model.num_timesteps),
                "mean_reward": f"{ev.mean_reward:.4f}",
                "success_rate": f"{ev.success_rate:.4f}",
                "collision_rate": f"{ev.collision_rate:.4f}",
                "wall_seconds": f"{elapsed:.1f}",
                "steps_per_second": f"{rate:.1f}",
            }
        )
        model.logger.record("eval/mean_reward", ev.mean_reward)
        model.logger.record("eval/success_rate", ev.success_rate)
        model.logger.dump(model.num_timesteps)
        write_csv_rows(evaluation_path, rows, EVALUATION_COLUMNS)
        with atomic_write(model_path) as handle:  # a kill mid-save keeps the last one
            model.save(handle)
        with atomic_write(buffer_path) as handle:
            model.save_replay_buffer(handle)
        plot_learning_curve(run_dir, rows, references, title)
        if bar is not None:
            bar.set_postfix(success=f"{ev.success_rate:.2f}", reward=f"{ev.mean_reward:+.2f}")

    class EpochEnd(BaseCallback):
        def _on_step(self) -> bool:
            steps = self.model.num_timesteps
            if bar is not None:
                bar.update(steps - bar.n)
            if steps // config.epoch_steps > len(rows):
                evaluate_now()
            return True

    try:
        remaining = config.total_steps - done
        if remaining > 0:
            model.learn(
                remaining, callback=EpochEnd(), reset_num_timesteps=not resume, progress_bar=False
            )
        if not rows or int(rows[-1]["steps"]) < model.num_timesteps:
            evaluate_now()
    finally:
        if bar is not None:
            bar.close()
        venv.close()
        eval_env.close()
    elapsed = time.perf_counter() - started[0]
    return RunResult(
        run_dir=run_dir,
        steps=int(model.num_timesteps),
        final_success_rate=float(rows[-1]["success_rate"]),
        final_mean_reward=float(rows[-1]["mean_reward"]),
        best_success_rate=max(float(r["success_rate"]) for r in rows),
        references=references,
        steps_per_second=(model.num_timesteps - started[1]) / max(elapsed, 1e-9),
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


def _bar(total: int, initial: int):
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, desc="train TD3", unit="step", dynamic_ncols=True)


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
