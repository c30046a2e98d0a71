""":func:`run_experiment`: plan the tasks, run those not finished (resuming them), report.

See :mod:`lidar_nav_envs.experiment` for the folders it writes and where the runs train.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from lidar_nav_envs.cluster import DEFAULT_RETRIES, TaskOutput, run_tasks
from lidar_nav_envs.experiment.reporting import report
from lidar_nav_envs.experiment.setups import PAPER_SETUPS
from lidar_nav_envs.experiment.tasks import finished, plan
from lidar_nav_envs.experiment.training import run_task
from lidar_nav_envs.io import write_json
from lidar_nav_envs.progress import progress_bar
from lidar_nav_envs.rl import AgentConfig


def run_experiment(
    out: str | os.PathLike,
    *,
    setups: dict[str, dict[str, Any]] | None = None,
    seeds: Sequence[int] = (0, 1, 2),
    base: AgentConfig | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    storage: str | None = None,
    retries: int = DEFAULT_RETRIES,
    progress: bool = True,
    device: str = "auto",
    gpus_per_task: float | None = None,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    trust_pickle: bool = False,
) -> dict[str, Any]:
    """Plan, run (skipping finished tasks, resuming the others) and report the experiment.

    Tasks run in this process, ``workers`` processes or on the Ray cluster at ``ray_address``
    (:func:`lidar_nav_envs.cluster.run_tasks`, ``retries`` for dead workers); ``storage``:
    where the runs train (default: ``out``; see :mod:`lidar_nav_envs.experiment`);
    ``device``: the networks' torch device in every task (``"auto"``: a GPU where one is seen);
    ``gpus_per_task``: GPUs each Ray task asks for (default: 1 where ``device`` names a CUDA
    GPU, else 0; Ray hides the GPUs from tasks that ask for none, so ``"auto"`` trains on
    their CPUs unless this is set);
    ``on_result(summary)``: called with each task's summary (setup, seeds, final success
    rates) as the task ends, in the order they end; ``trust_pickle``: stable-baselines3 seeds
    stopped mid-run resume from their pickled files (:func:`lidar_nav_envs.rl.train_agent`;
    without it such a seed is refused by name).
    """
    out = Path(out)
    setups = setups or PAPER_SETUPS
    base = base or AgentConfig()
    tasks = plan(
        setups, seeds, base, out, device=device, storage=storage, trust_pickle=trust_pickle
    )
    todo = [task for task in tasks if not finished(task)]
    if gpus_per_task is None:
        gpus_per_task = 1.0 if device.startswith("cuda") else 0.0
    outputs = run_tasks(  # checks a Ray address at once, before anything is written
        run_task,
        todo,
        workers=workers,
        ray_address=ray_address,
        retries=retries,
        out=out,
        gpus_per_task=gpus_per_task,
    )
    write_json(
        out / "experiment.json",
        {
            "setups": setups,
            "seeds": list(seeds),
            "base": json.loads(json.dumps(asdict(base))),
            "workers": workers,
            "ray_address": ray_address,
            "storage": tasks[0].storage if tasks and tasks[0].storage else None,
        },
    )
    bar = (
        progress_bar(
            len(tasks),
            initial=len(tasks) - len(todo),
            description="experiment tasks",
            unit="task",
        )
        if progress
        else None
    )

    def on_done(output: TaskOutput) -> None:
        report(tasks, out)
        summary = output.summary
        if bar is not None:
            bar.update(1)
            finals = ", ".join(
                f"s{seed} {rate:.2f}"
                for seed, rate in zip(summary["seeds"], summary["final_success_rates"], strict=True)
            )
            bar.set_postfix(last=f"{summary['setup']}: {finals}")
        if on_result is not None:
            on_result(dict(summary))

    try:
        for output in outputs:
            on_done(output)
    finally:
        outputs.close()
        if bar is not None:
            bar.close()
    return report(tasks, out)
