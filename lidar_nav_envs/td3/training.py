"""The engine's training loop: several seeds of TD3, vectorised envs, evaluations, checkpoints.

Just past 500 lines: the loop, its evaluation and its checkpoint are one state (what a
checkpoint saves is what the loop advances), kept in one place.

One process trains the seeds of one setup together. Per vector step: one policy call for all
``seeds x num_envs`` envs (one vector env per seed, see :mod:`lidar_nav_envs.td3.envs`), one
encoder batch for all their observations (terminal ones included), one replay write; every
``train_every`` vector steps ``gradient_steps`` stacked updates of every seed. Every
``epoch_steps`` env steps (per seed) the deterministic policies play the evaluation episodes
(``seeds x eval_episodes`` envs in lockstep, episode ``i`` reset with ``eval_seed + i``, the
same episodes as :func:`lidar_nav_envs.episodes.evaluate`), then a checkpoint is written.

A run folder ``run_dir`` holds ``engine.json`` (what was run, and under ``machines`` what ran it:
:func:`lidar_nav_envs._runtime.machine_record`, one per session on a machine unlike the last)
and ``checkpoint.safetensors`` (networks, Adam moments, replay buffers, counters and generator
states of all seeds, written atomically; no pickle); each seed's ``evaluations.csv`` (the
columns of ``lidar-nav train``) goes to its seed folder: ``run_dir/seed-<k>`` by default, or
where ``seed_folders`` says (one seed may share ``run_dir`` itself, as ``lidar-nav train``
does).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from lidar_nav_envs import seeds as seed_streams
from lidar_nav_envs._runtime import check_precision, machine_record, machines_after
from lidar_nav_envs.episodes import EVALUATION_COLUMNS, Evaluation, evaluation_row, play_episodes
from lidar_nav_envs.io import atomic_write, read_csv_rows, write_csv_rows, write_json
from lidar_nav_envs.td3.config import Schedule, TD3Config
from lidar_nav_envs.td3.envs import StackEnvs, VectorEnvFactory, sync_vector_env
from lidar_nav_envs.td3.observations import ObservationBatcher

CHECKPOINT = "checkpoint.safetensors"


class EngineRunError(ValueError):
    """A run folder or argument does not fit the requested training (the message says how)."""


@dataclass(frozen=True)
class TimeSplit:
    """Where the wall time of a training went, seconds.

    ``env``: stepping and resetting the training envs; ``encoding``: the frozen encoder on
    their observations; ``update``: replay sampling and gradient updates; ``evaluation``:
    the evaluation episodes (their encoding included); ``rest``: policy calls, noise, replay
    writes, checkpoints.
    """

    env: float
    encoding: float
    update: float
    evaluation: float
    rest: float

    @property
    def total(self) -> float:
        return self.env + self.encoding + self.update + self.evaluation + self.rest


@dataclass(frozen=True)
class EngineResult:
    """What :func:`train_seeds` did.

    ``steps``: env steps per seed at the end; ``steps_per_second``: env steps of one seed per
    wall second in this call; ``aggregate_steps_per_second``: of all seeds together.
    """

    run_dir: Path
    seeds: tuple[int, ...]
    steps: int
    final_success_rates: tuple[float, ...]
    best_success_rates: tuple[float, ...]
    steps_per_second: float
    aggregate_steps_per_second: float
    utd_ratio: float
    time_split: TimeSplit


def seed_dir(run_dir: str | os.PathLike, seed: int) -> Path:
    """The folder of one seed's evaluations inside a run folder."""
    return Path(run_dir) / f"seed-{int(seed)}"


def train_seeds(
    make_env: Callable[[], gym.Env],
    run_dir: str | os.PathLike,
    *,
    seeds: Sequence[int],
    td3: TD3Config | None = None,
    schedule: Schedule | None = None,
    encoder: Any = None,
    encoder_precision: str = "fp32",
    resume: bool = False,
    device: str = "cpu",
    progress: bool = False,
    description: dict[str, Any] | None = None,
    seed_folders: Sequence[str | os.PathLike] | None = None,
    on_evaluation: Callable[[int, list[dict[str, Any]]], None] | None = None,
    make_vector_env: VectorEnvFactory | None = None,
) -> EngineResult:
    """Train TD3 agents for ``seeds`` together (or resume them); returns the figures.

    Args:
        make_env: builds one env (the evaluation envs, and the training envs unless
            ``make_vector_env`` builds them); with an ``encoder`` it must observe the scan
            (``observation="scan"``, optionally with the goal).
        run_dir: the run folder (see the module docstring).
        seeds: the agents' seeds (distinct non-negative integers); seed ``k``'s curve depends
            on ``k`` and the configuration only.
        td3, schedule: hyper-parameters and schedule (default: ``lidar-nav train``'s).
        encoder: a frozen encoder for latent observations (see :class:`ObservationBatcher`).
        encoder_precision: ``"fp32"`` or ``"bf16"``.
        resume: continue the run in ``run_dir`` from its last checkpoint.
        device: torch device of the networks (``"cpu"``, ``"cuda"``).
        progress: show a progress bar.
        description: recorded in ``engine.json`` beside the configuration (e.g. the setup),
            and compared on resume.
        seed_folders: where each seed's ``evaluations.csv`` goes (default:
            ``run_dir/seed-<k>``), one folder per seed in the order of ``seeds``.
        on_evaluation: called after every evaluation as ``on_evaluation(seed, rows)`` with the
            seed's rows of ``evaluations.csv`` so far (e.g. to redraw its learning curve).
        make_vector_env: builds one seed's training envs, ``make_vector_env(num_envs)`` -> a
            vector env with ``SAME_STEP`` autoreset whose sub-envs are ``make_env``'s envs (e.g.
            a native vector env, ``gymnasium.make_vec(..., vectorization_mode=
            "vector_entry_point", autoreset_mode=SAME_STEP)``); default: a ``SyncVectorEnv`` of
            ``make_env``. The evaluation envs are always ``make_env``'s. A vector env that draws
            its sub-envs' sensor noise from one generator (the native one) gives other, equally
            reproducible, runs than ``SyncVectorEnv`` when the noise is on; without noise the
            same.
    """
    import torch

    td3, schedule = td3 or TD3Config(), schedule or Schedule()
    seeds = tuple(int(s) for s in seeds)
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise EngineRunError(f"seeds must be distinct non-negative integers, got {seeds}")
    run_dir = Path(run_dir)
    folders = (
        [seed_dir(run_dir, s) for s in seeds]
        if seed_folders is None
        else [Path(f) for f in seed_folders]
    )
    if len(folders) != len(seeds):
        raise EngineRunError(f"{len(seeds)} seeds need as many seed folders, got {len(folders)}")
    precision = check_precision(encoder_precision, "encoder_precision") if encoder else "fp32"
    machine = machine_record(precision=precision, device=str(device))
    _open_run(run_dir, seeds, td3, schedule, description, resume, folders, machine)
    trainer = _Trainer(
        make_env, make_vector_env, seeds, td3, schedule, encoder, encoder_precision, device
    )
    trainer.folders, trainer.on_evaluation = folders, on_evaluation
    try:
        if resume and (run_dir / CHECKPOINT).exists():
            trainer.load(run_dir)
        trainer.rows = [
            schedule.resumed_evaluations(read_csv_rows(f / "evaluations.csv"), trainer.steps)
            for f in folders
        ]
        with torch.random.fork_rng(devices=[]):
            return trainer.run(run_dir, progress)
    finally:
        trainer.close()


def _open_run(
    run_dir: Path,
    seeds: tuple[int, ...],
    td3: TD3Config,
    schedule: Schedule,
    description: dict[str, Any] | None,
    resume: bool,
    folders: list[Path],
    machine: dict[str, Any],
) -> None:
    record = json.loads(
        json.dumps(
            {
                "seeds": list(seeds),
                "td3": asdict(td3),
                "schedule": asdict(schedule),
                "description": description or {},
            }
        )
    )
    path = run_dir / "engine.json"
    earlier = None
    if resume:
        if not path.exists():
            raise EngineRunError(f"nothing to resume in {run_dir}: no engine.json")
        recorded = json.loads(path.read_text())
        earlier = recorded.pop("machines", None)
        if _without_budget(recorded) != _without_budget(record):
            raise EngineRunError(
                f"{run_dir} holds a run with another configuration or seeds (only the budget, "
                "total_steps, may change on resume)"
            )
    else:
        used = [p for p in (path, run_dir / CHECKPOINT) if p.exists()]
        used += [f / "evaluations.csv" for f in folders if (f / "evaluations.csv").exists()]
        if used:
            raise EngineRunError(
                f"{run_dir} holds a run already ({used[0].name}): resume that run "
                "(resume=True) or choose a new folder"
            )
    record["machines"] = machines_after(earlier, machine)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json(path, record)


def _without_budget(record: dict[str, Any]) -> dict[str, Any]:
    """An ``engine.json`` record without its budget (``total_steps``, wherever it appears):
    a resumed run may train on to a new budget."""
    if isinstance(record, dict):
        return {k: _without_budget(v) for k, v in record.items() if k != "total_steps"}
    return record


class _Trainer:
    """The state of one stacked training (envs, learners, buffers, counters, generators)."""

    def __init__(
        self,
        make_env: Callable[[], gym.Env],
        make_vector_env: VectorEnvFactory | None,
        seeds: tuple[int, ...],
        td3: TD3Config,
        schedule: Schedule,
        encoder: Any,
        encoder_precision: str,
        device: str,
    ) -> None:
        import torch

        from lidar_nav_envs.td3.learner import StackedTD3
        from lidar_nav_envs.td3.replay import StackedReplayBuffer

        self.seeds, self.td3, self.schedule = seeds, td3, schedule
        count = len(seeds)
        # sub-env k * num_envs + j is seed k's env j, in seed k's own vector env
        self.envs = StackEnvs(make_vector_env or sync_vector_env(make_env), count, td3.num_envs)
        self.eval_envs = [make_env() for _ in range(count * schedule.eval_episodes)]
        first = self.eval_envs[0]
        action_space = first.action_space
        if not isinstance(action_space, gym.spaces.Box) or not np.allclose(
            action_space.low, -action_space.high
        ):
            raise EngineRunError(
                f"the TD3 engine needs a symmetric Box action space, got {action_space}"
            )
        self.action_scale = np.asarray(action_space.high, dtype=np.float32)
        self.action_dim = int(np.prod(action_space.shape))
        lidar = getattr(first.unwrapped, "lidar", None)
        self.batcher = ObservationBatcher(
            first.observation_space, encoder=encoder, lidar=lidar, precision=encoder_precision
        )
        generators = [
            torch.Generator().manual_seed(
                int(seed_streams.stream(s, seed_streams.TD3_NETWORKS).integers(2**63))
            )
            for s in seeds
        ]
        self.learner = StackedTD3(
            self.batcher.features, self.action_dim, td3, generators, device=device
        )
        self.buffer = StackedReplayBuffer(
            count, td3.buffer_size, self.batcher.features, self.action_dim
        )
        self.exploration = [seed_streams.stream(s, seed_streams.TD3_EXPLORATION) for s in seeds]
        self.replay_rngs = [seed_streams.stream(s, seed_streams.TD3_REPLAY) for s in seeds]
        self.steps = 0  # env steps per seed
        self.vector_steps = 0
        self.epochs = 0  # evaluations done in all sessions (the checkpoint's; seeds resets)
        self.rows: list[list[dict[str, Any]]] = []
        self.folders: list[Path] = []
        self.on_evaluation: Callable[[int, list[dict[str, Any]]], None] | None = None
        self.clock = {"env": 0.0, "encoding": 0.0, "update": 0.0, "evaluation": 0.0}

    # -- one vector step ---------------------------------------------------------------------

    def _reset_envs(self) -> np.ndarray:
        """Reset every training env, env ``j`` of seed ``s`` from its stream for this epoch."""
        seeds = [
            int(seed_streams.stream(s, seed_streams.TD3_ENVS, j, self.epochs).integers(2**31))
            for s in self.seeds
            for j in range(self.td3.num_envs)
        ]
        features = self._features(self.envs.reset(seeds))
        return features.reshape(len(self.seeds), self.td3.num_envs, -1)

    def _features(self, observations: list[Any]) -> np.ndarray:
        before = self.batcher.encode_seconds
        features = self.batcher(observations)
        self.clock["encoding"] += self.batcher.encode_seconds - before
        return features

    def _explore(self, observations: np.ndarray) -> np.ndarray:
        """Scaled actions ``(seeds, num_envs, action_dim)`` with exploration noise."""
        shape = (self.td3.num_envs, self.action_dim)
        if self.steps < self.td3.learning_starts:
            actions = np.stack([g.uniform(-1, 1, size=shape) for g in self.exploration])
        else:
            actions = self.learner.act(observations)
        sigma = self.td3.action_noise
        noise = np.stack([g.normal(0.0, sigma, size=shape) for g in self.exploration])
        return np.clip(actions + noise, -1.0, 1.0).astype(np.float32)

    def _step(self, observations: np.ndarray) -> np.ndarray:
        actions = self._explore(observations)
        flat = (actions * self.action_scale).reshape(-1, self.action_dim)
        start = time.perf_counter()
        outcome, rewards, terminated, truncated, finals = self.envs.step(flat)
        self.clock["env"] += time.perf_counter() - start
        ended = np.flatnonzero(terminated | truncated)
        # one encoder batch: each env's next observation (an ended episode's last one), then
        # the first observations of the episodes that start in their place
        starts = [outcome[i] for i in ended]
        for i in ended:
            outcome[i] = finals[i]
        features = self._features(outcome + starts)
        count = len(flat)
        next_features, current = features[:count], features[:count].copy()
        current[ended] = features[count:]
        shape = (len(self.seeds), self.td3.num_envs)
        self.buffer.add(
            observations=observations,
            actions=actions,
            rewards=np.asarray(rewards, dtype=np.float32).reshape(shape),
            next_observations=next_features.reshape(*shape, -1),
            dones=np.asarray(terminated, dtype=np.float32).reshape(shape),
        )
        return current.reshape(*shape, -1)

    def _train(self) -> None:
        import torch

        from lidar_nav_envs.td3.learner import Batches

        start = time.perf_counter()
        td3 = self.td3
        arrays = self.buffer.sample(self.replay_rngs, td3.gradient_steps, td3.batch_size)
        noise = np.stack(
            [
                g.normal(0.0, td3.target_policy_noise, size=(td3.gradient_steps, td3.batch_size, 2))
                for g in self.replay_rngs
            ],
            axis=1,
        )
        device = self.learner.device

        def tensor(array: np.ndarray, trailing: bool = False) -> torch.Tensor:
            t = torch.from_numpy(np.ascontiguousarray(array, dtype=np.float32)).to(device)
            return t.unsqueeze(-1) if trailing else t

        self.learner.train(
            Batches(
                observations=tensor(arrays["observations"]),
                actions=tensor(arrays["actions"]),
                rewards=tensor(arrays["rewards"], trailing=True),
                next_observations=tensor(arrays["next_observations"]),
                dones=tensor(arrays["dones"], trailing=True),
                noise=tensor(noise[..., : self.action_dim]),
            )
        )
        self.clock["update"] += time.perf_counter() - start

    # -- the run -----------------------------------------------------------------------------

    def run(self, run_dir: Path, progress: bool) -> EngineResult:
        from lidar_nav_envs.progress import progress_bar

        total = self.schedule.total_steps
        bar = (
            progress_bar(total, initial=self.steps, description="train TD3", unit="step")
            if progress
            else None
        )
        started, first_steps = time.perf_counter(), self.steps
        self._started = (started, first_steps)
        observations = self._reset_envs()
        while self.steps < total:
            observations = self._step(observations)
            self.steps += self.td3.num_envs
            self.vector_steps += 1
            if (
                self.steps > self.td3.learning_starts
                and self.td3.gradient_steps > 0
                and self.vector_steps % self.td3.train_every == 0
            ):
                self._train()
            if bar is not None:
                bar.update(self.td3.num_envs)
            if self.schedule.epoch_ends(self.steps - self.td3.num_envs, self.steps):
                self._evaluate_and_save(run_dir, bar)
        if not self.rows[0] or int(self.rows[0][-1]["steps"]) < self.steps:
            self._evaluate_and_save(run_dir, bar)
        if bar is not None:
            bar.close()
        elapsed = time.perf_counter() - started
        rate = (self.steps - first_steps) / max(elapsed, 1e-9)
        measured = sum(self.clock.values())
        return EngineResult(
            run_dir=run_dir,
            seeds=self.seeds,
            steps=self.steps,
            final_success_rates=tuple(float(r[-1]["success_rate"]) for r in self.rows),
            best_success_rates=tuple(max(float(x["success_rate"]) for x in r) for r in self.rows),
            steps_per_second=rate,
            aggregate_steps_per_second=rate * len(self.seeds),
            utd_ratio=self.td3.utd_ratio,
            time_split=TimeSplit(**self.clock, rest=max(elapsed - measured, 0.0)),
        )

    def _evaluate_and_save(self, run_dir: Path, bar: Any) -> None:
        start = time.perf_counter()
        encoding = self.clock["encoding"]
        evaluations = self.evaluate()
        self.clock["encoding"] = encoding  # evaluation time includes its encoding
        now = time.perf_counter()
        self.clock["evaluation"] += now - start
        elapsed = now - self._started[0]
        rate = (self.steps - self._started[1]) / max(elapsed, 1e-9)
        self.epochs += 1
        for k, ev in enumerate(evaluations):
            self.rows[k].append(
                evaluation_row(
                    epoch=len(self.rows[k]) + 1,
                    steps=self.steps,
                    mean_reward=ev.mean_reward,
                    success_rate=ev.success_rate,
                    collision_rate=ev.collision_rate,
                    wall_seconds=elapsed,
                    steps_per_second=rate,
                )
            )
            write_csv_rows(self.folders[k] / "evaluations.csv", self.rows[k], EVALUATION_COLUMNS)
        self.save(run_dir)
        if self.on_evaluation is not None:
            for seed, rows in zip(self.seeds, self.rows, strict=True):
                self.on_evaluation(seed, rows)
        if bar is not None:
            success = np.mean([ev.success_rate for ev in evaluations])
            bar.set_postfix(success=f"{success:.2f}")

    def evaluate(self) -> list[Evaluation]:
        """The deterministic policies on the evaluation episodes, one evaluation per seed.

        Seed ``k``'s policy plays episodes ``0..eval_episodes-1`` (reset with ``eval_seed + i``)
        in its own envs; every step encodes and acts for all seeds' envs still playing at once.
        """
        episodes, seed = self.schedule.eval_episodes, self.schedule.eval_seed
        count = len(self.eval_envs)
        features = np.zeros((count, self.batcher.features), dtype=np.float32)

        def act(indices: list[int], observations: list[Any]) -> np.ndarray:
            features[indices] = self._features(observations)
            actions = self.learner.act(features.reshape(len(self.seeds), episodes, -1))
            return (actions * self.action_scale).reshape(count, -1)[indices]

        played = play_episodes(act, self.eval_envs, [seed + i % episodes for i in range(count)])
        return [
            Evaluation.of(played[k * episodes : (k + 1) * episodes], agent=f"seed-{s}")
            for k, s in enumerate(self.seeds)
        ]

    # -- checkpoints -------------------------------------------------------------------------

    def save(self, run_dir: Path) -> None:
        """Write ``checkpoint.safetensors`` atomically (a kill mid-write keeps the last one)."""
        import torch
        from safetensors.torch import save

        tensors = {k: v.detach().cpu().contiguous() for k, v in self.learner.tensors().items()}
        for name, array in self.buffer.stored().items():
            tensors[f"replay.{name}"] = torch.from_numpy(np.ascontiguousarray(array))
        metadata = {
            "counters": json.dumps(
                {
                    "steps": self.steps,
                    "vector_steps": self.vector_steps,
                    "epochs": self.epochs,
                    "replay_position": self.buffer.position,
                }
            ),
            "generators": json.dumps(
                {
                    "exploration": [g.bit_generator.state for g in self.exploration],
                    "replay": [g.bit_generator.state for g in self.replay_rngs],
                }
            ),
        }
        with atomic_write(run_dir / CHECKPOINT) as handle:
            handle.write(save(tensors, metadata=metadata))

    def load(self, run_dir: Path) -> None:
        from safetensors import safe_open

        path = run_dir / CHECKPOINT
        with safe_open(str(path), framework="pt") as handle:
            metadata = handle.metadata()
            tensors = {key: handle.get_tensor(key) for key in handle.keys()}
        counters = json.loads(metadata["counters"])
        generators = json.loads(metadata["generators"])
        self.learner.load_tensors(tensors)
        prefix = "replay."
        self.buffer.restore(
            {k[len(prefix) :]: v.numpy() for k, v in tensors.items() if k.startswith(prefix)},
            counters["replay_position"],
        )
        for g, state in zip(self.exploration, generators["exploration"], strict=True):
            g.bit_generator.state = state
        for g, state in zip(self.replay_rngs, generators["replay"], strict=True):
            g.bit_generator.state = state
        self.steps = int(counters["steps"])
        self.vector_steps = int(counters["vector_steps"])
        self.epochs = int(counters["epochs"])

    def close(self) -> None:
        self.envs.close()
        for env in self.eval_envs:
            env.close()
