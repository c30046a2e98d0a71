"""Training one task, in whichever process runs it: this one, a worker process or a Ray task
(:func:`lidar_nav_envs.cluster.run_tasks` ships :func:`run_task` and its :class:`Task` there by
pickling, so both stay module-level)."""

from __future__ import annotations

from pathlib import Path

from lidar_nav_envs.cluster import TaskOutput, folder_files
from lidar_nav_envs.experiment.tasks import ENGINE_RECORD, Task
from lidar_nav_envs.storage import Storage

SEED_FILES = ("config.json", "evaluations.csv", "references.json", "learning_curve.png")
"""What a task sends back of each seed's run folder (into ``<out>/<setup>/seed-<k>/``)."""


def run_task(task: Task) -> TaskOutput:
    """Train one task (resuming its folders in the storage); runs in a worker. Returns each
    seed's small files and final figures."""
    import torch

    from lidar_nav_envs.rl import train_agents

    torch.set_num_threads(1)
    setup_key = task.relative(str(Path(task.run_dir).parent))
    names = list(dict.fromkeys(Path(f).name for f in (task.run_dir, *task.seed_dirs)))
    storage = Storage(task.storage or str(task.driver_folder))
    with storage.workspace(setup_key, parts=names) as workspace:
        run_dir = workspace.folder / Path(task.run_dir).name
        seed_dirs = [workspace.folder / Path(f).name for f in task.seed_dirs]
        marker = ENGINE_RECORD if task.config.engine == "fast" else "config.json"
        results = train_agents(
            task.config,
            task.seeds,
            run_dir,
            seed_folders=seed_dirs,
            resume=(run_dir / marker).exists(),
            progress=False,
            device=task.device,
            trust_pickle=task.trust_pickle,
        )
        files = folder_files(run_dir, [ENGINE_RECORD], under=task.key)
        for driver_folder, folder in zip(task.seed_dirs, seed_dirs, strict=True):
            files.update(folder_files(folder, SEED_FILES, under=task.relative(driver_folder)))
    return TaskOutput(
        key=task.key,
        summary={
            "setup": task.setup,
            "seeds": list(task.seeds),
            "steps": [result.steps for result in results],
            "final_success_rates": [result.final_success_rate for result in results],
            "steps_per_second": [result.steps_per_second for result in results],
        },
        files=files,
    )
