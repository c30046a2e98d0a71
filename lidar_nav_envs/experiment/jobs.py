"""The plan of an experiment: its jobs (a setup's stack of seeds, or one seed) and which of
them the driver's folder shows finished."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from lidar_nav_envs._validation import refuse_renamed
from lidar_nav_envs.experiment.setups import RENAMED_SETUPS, setup_config
from lidar_nav_envs.io import read_csv_rows
from lidar_nav_envs.rl import AgentConfig
from lidar_nav_envs.storage import Storage

ENGINE_RECORD = "engine.json"
"""What a job sends back of a stack's engine folder (where the driver finds its stacks)."""


@dataclass(frozen=True)
class Job:
    """One training job: the seeds of a setup trained together (batched engine) or one seed.

    ``run_dir``: the engine's folder of a stack, or the seed's own folder; ``seed_dirs``: each
    seed's run folder, in the order of ``seeds`` (both in the driver's folder ``out``, where
    the job's small files land); ``storage``: where the job trains, at the same places
    relative to ``out`` (``""``: in ``out`` itself); ``device``: the networks' torch device
    (``"auto"``: a GPU where the worker's torch sees one); ``trust_pickle``: a
    stable-baselines3 seed stopped mid-run may resume from its pickled files
    (:func:`lidar_nav_envs.rl.train_agent`).
    """

    setup: str
    seeds: tuple[int, ...]
    config: AgentConfig
    run_dir: str
    seed_dirs: tuple[str, ...]
    device: str = "auto"
    out: str = ""
    storage: str = ""
    trust_pickle: bool = False

    @property
    def driver_folder(self) -> Path:
        """The experiment folder (``out``; by default the folder above the setup's)."""
        return Path(self.out) if self.out else Path(self.run_dir).parent.parent

    @property
    def key(self) -> str:
        """The job's run folder relative to ``out``, e.g. ``oracle/engine-seeds-0-1``."""
        return self.relative(self.run_dir)

    def relative(self, folder: str) -> str:
        """``folder`` (one of the job's) relative to the driver's folder."""
        return Path(folder).relative_to(self.driver_folder).as_posix()


def stack_folder(folder: Path, seeds: Sequence[int]) -> Path:
    """The engine's folder of the stack of ``seeds`` in a setup's folder."""
    return folder / ("engine-seeds-" + "-".join(str(s) for s in seeds))


def _stacks(folder: Path, seeds: Sequence[int]) -> list[tuple[int, ...]]:
    """The stacks of a setup: those begun in ``folder`` that hold any of ``seeds`` (resumed
    whole), then one new stack of the seeds that none of them holds."""
    stacks: list[tuple[int, ...]] = []
    for record in sorted(folder.glob(f"engine-seeds-*/{ENGINE_RECORD}")):
        recorded = tuple(int(s) for s in json.loads(record.read_text())["seeds"])
        if set(recorded) & set(seeds):
            stacks.append(recorded)
    covered = {s for stack in stacks for s in stack}
    rest = tuple(int(s) for s in seeds if s not in covered)
    return stacks + ([rest] if rest else [])


def plan(
    setups: dict[str, dict[str, Any]],
    seeds: Sequence[int],
    base: AgentConfig,
    out: Path,
    *,
    device: str = "auto",
    storage: str | None = None,
    trust_pickle: bool = False,
) -> list[Job]:
    """The jobs of the experiment; a setup's fields override ``base``.

    A batched-engine setup is one job per stack of seeds (see :func:`_stacks`), a
    stable-baselines3 setup one job per seed. ``storage``: where they train (default:
    ``out``); ``trust_pickle``: see :class:`Job`.
    """
    out = Path(out).absolute()
    where = Storage(storage).uri if storage else ""
    jobs = []
    for name, overrides in setups.items():
        refuse_renamed("the setup", name, RENAMED_SETUPS)
        config = setup_config(base, overrides)
        folder = out / name
        groups = (
            _stacks(folder, seeds) if config.engine == "batched" else [(int(s),) for s in seeds]
        )
        for group in groups:
            seed_dirs = tuple(str(folder / f"seed-{s}") for s in group)
            run_dir = (
                str(stack_folder(folder, group)) if config.engine == "batched" else seed_dirs[0]
            )
            jobs.append(
                Job(
                    name,
                    group,
                    replace(config, seed=group[0]),
                    run_dir,
                    seed_dirs,
                    device=device,
                    out=str(out),
                    storage=where,
                    trust_pickle=trust_pickle,
                )
            )
    return jobs


def finished(job: Job) -> bool:
    """Whether the driver's folder shows every seed of ``job`` trained to its budget (the same
    run, its last evaluation at ``total_steps`` or beyond)."""
    from lidar_nav_envs.rl import holds_this_run

    for seed, folder in zip(job.seeds, job.seed_dirs, strict=True):
        rows = read_csv_rows(Path(folder) / "evaluations.csv")
        if not holds_this_run(replace(job.config, seed=seed), folder) or not rows:
            return False
        if int(rows[-1]["steps"]) < job.config.total_steps:
            return False
    return True


def seed_folders(jobs: Sequence[Job]) -> list[tuple[str, int, Path]]:
    """``(setup, seed, run folder)`` of every seed of the jobs."""
    return [
        (job.setup, seed, Path(folder))
        for job in jobs
        for seed, folder in zip(job.seeds, job.seed_dirs, strict=True)
    ]
