"""Job functions for the executor tests: they run in worker processes and on Ray workers
(Ray pickles this module by value: see ``test_cluster.ray_cluster``)."""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass, replace
from pathlib import Path

from lidar_nav_envs import experiment
from lidar_nav_envs.cluster import JobOutput
from lidar_nav_envs.run_folder import CONFIG_FILE
from lidar_nav_envs.storage import Storage
from lidar_nav_envs.vae_sweep import SweepPoint, sweep_point

WAIT_LIMIT_S = 120.0
"""How long a waiting job waits before it fails (so a broken test fails rather than hangs)."""


@dataclass(frozen=True)
class Step:
    """A job that writes one file; ``wait_for``: first wait until this file exists;
    ``error``: raise a ``ValueError`` with this message instead; ``kill_once``: unless this
    file exists, create it and kill the job's own process (SIGKILL)."""

    key: str
    wait_for: str | None = None
    error: str | None = None
    kill_once: str | None = None


def step(job: Step) -> JobOutput:
    if job.error is not None:
        raise ValueError(job.error)
    if job.kill_once is not None and not Path(job.kill_once).exists():
        Path(job.kill_once).write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    if job.wait_for is not None:
        waited = 0.0
        while not Path(job.wait_for).exists():
            if waited > WAIT_LIMIT_S:
                raise TimeoutError(f"{job.key}: {job.wait_for} never appeared")
            time.sleep(0.02)
            waited += 0.02
    return JobOutput(
        key=job.key,
        summary={"pid": os.getpid()},
        files={f"steps/{job.key}.txt": job.key.encode()},
    )


def visible_gpus(job: Step) -> JobOutput:
    """The GPUs that Ray gave the job (its ``CUDA_VISIBLE_DEVICES``)."""
    return JobOutput(key=job.key, summary={"gpus": os.environ.get("CUDA_VISIBLE_DEVICES")})


KILL_MARKER = "killed-after-first-checkpoint.csv"
"""In a point's storage folder: the log as it stood when the first attempt killed itself."""


def sweep_point_killed_once(point: SweepPoint) -> JobOutput:
    """:func:`sweep_point`, but the first attempt kills its own process (SIGKILL, as a node
    failure would) right after the training's first checkpoint, leaving the log it had then
    as :data:`KILL_MARKER` in the point's storage folder."""
    folder = Path(Storage(point.storage).location(point.key))
    marker = folder / KILL_MARKER
    if not marker.exists():
        import torch

        from lidar_nav_envs.vae_training import train_vae

        if point.threads is not None:
            torch.set_num_threads(point.threads)

        run_dir = folder / "run"

        def die() -> None:
            marker.write_bytes((run_dir / "log.csv").read_bytes())
            os.kill(os.getpid(), signal.SIGKILL)

        train_vae(
            point.training, point.dataset, run_dir, resume=(run_dir / CONFIG_FILE).exists(),
            on_checkpoint=die,
        )  # fmt: skip
    return sweep_point(point)


def experiment_task_killed_once(job: experiment.Job) -> JobOutput:
    """The experiment's job, but the first attempt trains to half the budget (checkpointed in
    the storage), keeps its seeds' logs as they stood (``<seed folder>/`` :data:`KILL_MARKER`
    in the storage) and kills its own process (SIGKILL); the retry trains on to the budget."""
    storage = Path(Storage(job.storage).location(job.key))
    marker = storage / KILL_MARKER
    if not marker.exists():
        half = replace(job.config, total_steps=job.config.total_steps // 2)
        experiment.run_job(replace(job, config=half))
        for folder in job.seed_dirs:
            seed_folder = storage.parent / Path(folder).name
            (seed_folder / KILL_MARKER).write_bytes((seed_folder / "evaluations.csv").read_bytes())
        marker.write_text("killed")
        os.kill(os.getpid(), signal.SIGKILL)
    return experiment.run_job(job)
