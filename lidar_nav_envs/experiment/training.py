"""Training one job, in whichever process runs it: this one, a worker process or a Ray task
(:func:`lidar_nav_envs.cluster.run_jobs` ships :func:`run_job` and its :class:`Job` there by
pickling, so both stay module-level)."""

from __future__ import annotations

from pathlib import Path

from lidar_nav_envs.cluster import JobOutput, folder_files
from lidar_nav_envs.experiment.jobs import ENGINE_RECORD, Job
from lidar_nav_envs.storage import Storage

SEED_FILES = ("config.json", "evaluations.csv", "references.json", "learning_curve.png")
"""What a job sends back of each seed's run folder (into ``<out>/<setup>/seed-<k>/``)."""


def run_job(job: Job) -> JobOutput:
    """Train one job (resuming its folders in the storage); runs in a worker, on the torch
    threads of its config (``torch_threads``, one by default). Returns each seed's small files
    and final figures."""
    from lidar_nav_envs.rl import train_agents

    setup_key = job.relative(str(Path(job.run_dir).parent))
    names = list(dict.fromkeys(Path(f).name for f in (job.run_dir, *job.seed_dirs)))
    storage = Storage(job.storage or str(job.driver_folder))
    with storage.workspace(setup_key, parts=names) as workspace:
        run_dir = workspace.folder / Path(job.run_dir).name
        seed_dirs = [workspace.folder / Path(f).name for f in job.seed_dirs]
        marker = ENGINE_RECORD if job.config.engine == "batched" else "config.json"
        results = train_agents(
            job.config,
            job.seeds,
            run_dir,
            seed_folders=seed_dirs,
            resume=(run_dir / marker).exists(),
            progress=False,
            device=job.device,
            trust_pickle=job.trust_pickle,
        )
        files = folder_files(run_dir, [ENGINE_RECORD], under=job.key)
        for driver_folder, folder in zip(job.seed_dirs, seed_dirs, strict=True):
            files.update(folder_files(folder, SEED_FILES, under=job.relative(driver_folder)))
    return JobOutput(
        key=job.key,
        summary={
            "setup": job.setup,
            "seeds": list(job.seeds),
            "steps": [result.steps for result in results],
            "final_success_rates": [result.final_success_rate for result in results],
            "steps_per_second": [result.steps_per_second for result in results],
        },
        files=files,
    )
