"""What a TD3 run is: :class:`AgentConfig`, the setups and engines it names, and its run folder's
identity (``config.json``: what it records, what a resumed run may change, opening the folder).

Imports neither torch nor stable-baselines3.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym

from lidar_nav_envs._runtime import (
    RETIRED_PRECISION,
    RETIRED_PRECISION_RECORD,
    check_precision,
    machine_record,
)
from lidar_nav_envs._validation import check_integer, check_number, refuse_renamed
from lidar_nav_envs.run_folder import RunFolderError, holds_run, open_run_folder

Observation = Literal["latent", "range-encoder", "image-encoder", "ranges", "oracle"]
Engine = Literal["batched", "sb3"]
ENGINES: tuple[Engine, ...] = ("batched", "sb3")
RENAMED_ENGINES: dict[str, Engine] = {"fast": "batched"}
"""Engine names used before 0.1.0, refused with the current one."""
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


@dataclass(frozen=True)
class AgentConfig:
    """A TD3 training run.

    Attributes:
        env_id: a registered id (``SimpleRoom-v0``, ``ClutteredRoom-v0``).
        observation: one of :data:`OBSERVATIONS` (see :mod:`lidar_nav_envs.rl`).
        encoder: the frozen encoder for ``"latent"`` (a bundled name or ``module:attribute``).
        encoder_precision: ``"fp32"`` (default, on every machine) or ``"bf16"`` (only when
            asked for: about 4x faster encoding with AMX, slower where torch emulates it, and
            another run: latents differ by about 0.005), for torch encoders. The run records it;
            loading, evaluating and exporting the run use the same on any machine.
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
        engine: ``"batched"`` or ``"sb3"`` (see :mod:`lidar_nav_envs.rl`); ``None`` (default): the
            batched engine, except for the end-to-end encoders, which only ``"sb3"`` trains. The
            resolved engine is what the config holds (and records).
        torch_threads: torch's intra-op threads while the run trains (default 1, from the CLI
            and from Python alike; the caller's count is restored afterwards). Another count
            is another run: fp32 latents differ by about 1e-6 between thread counts and TD3
            amplifies it (docs/reliability.md); the experiment trains one job per core.
    """

    env_id: str = "SimpleRoom-v0"
    observation: Observation = "latent"
    encoder: str | None = "range-vae-simple-k16-small-objects-x20"
    encoder_precision: str = "fp32"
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
    torch_threads: int = 1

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
        check_precision(self.encoder_precision, f"{name}.encoder_precision")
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
        check_integer(name, "torch_threads", self.torch_threads, low=1, high=1024)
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
        refuse_renamed(f"{type(self).__name__}.engine", self.engine, RENAMED_ENGINES)
        if self.engine is None:
            return "sb3" if end_to_end else "batched"
        if self.engine not in ENGINES:
            raise ValueError(
                f"{type(self).__name__}.engine must be one of {ENGINES} or None, got "
                f"{self.engine!r}"
            )
        if self.engine == "batched" and end_to_end:
            raise ValueError(
                f"the batched engine trains frozen encoders and plain observations; observation "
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
        # records made before torch_threads was a field: lidar-nav train's one thread
        "torch_threads": 1,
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


def read_agent_config(run_dir: str | os.PathLike) -> AgentConfig:
    """The :class:`AgentConfig` that an agent's run folder records in its ``config.json``.

    Raises:
        TrainingRunError: the folder holds no agent's run (the message says what it holds).
    """
    folder = Path(run_dir)
    path = folder / "config.json"
    if not path.is_file():
        what = "does not exist" if not folder.exists() else "has no config.json"
        raise TrainingRunError(f"{folder} is not an agent's run folder: it {what}")
    try:
        record = run_identity(json.loads(path.read_text()))
    except (json.JSONDecodeError, AttributeError, TypeError) as error:
        raise TrainingRunError(f"{path} is not a run record: {error}") from error
    if record.get("encoder_precision") == RETIRED_PRECISION:
        raise TrainingRunError(f"{path} {RETIRED_PRECISION_RECORD} (its encoder_precision)")
    if record.get("observation") is None:
        raise TrainingRunError(
            f"{folder} is not an agent's run folder: its config.json records no observation (a "
            "VAE training run? `lidar-nav export-vae` makes a model of it to benchmark)"
        )
    known = {f.name for f in fields(AgentConfig)}
    try:
        return AgentConfig(**{k: v for k, v in record.items() if k in known})
    except (TypeError, ValueError) as error:
        raise TrainingRunError(f"{path} records a config this version refuses: {error}") from error


def open_run(config: AgentConfig, run_dir: str | os.PathLike, *, resume: bool) -> Path:
    """Open ``run_dir`` for a new run of ``config``, or resume the run of ``config`` it holds
    (only :data:`BUDGET_FIELDS` may differ); ``config.json`` then records ``config``, and under
    ``machines`` what ran (:func:`lidar_nav_envs._runtime.machine_record`)."""
    return open_run_folder(
        run_dir,
        recorded_config(config),
        resume=resume,
        identity=run_identity,
        may_change=BUDGET_FIELDS,
        error=TrainingRunError,
        machine=machine_record(precision=run_precision(config)),
    )


def run_precision(config: AgentConfig) -> str:
    """The precision of the torch computations that feed a run's numbers: the frozen
    encoder's (``encoder_precision``) for ``"latent"``; fp32 otherwise (the networks, and an
    end-to-end encoder, always train in fp32)."""
    return config.encoder_precision if config.observation == "latent" else "fp32"
