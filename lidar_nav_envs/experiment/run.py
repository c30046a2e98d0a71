""":func:`run_experiment`: plan the jobs, run those not finished (resuming them), report.

See :mod:`lidar_nav_envs.experiment` for the folders it writes and where the runs train.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from lidar_nav_envs._runtime import machine_record
from lidar_nav_envs.cluster import DEFAULT_RETRIES, JobOutput, run_jobs
from lidar_nav_envs.experiment.jobs import Job, finished, plan
from lidar_nav_envs.experiment.reporting import report
from lidar_nav_envs.experiment.setups import (
    DEFAULT_SETUPS,
    SETUPS,
    EncoderSetup,
    with_encoder_setups,
)
from lidar_nav_envs.experiment.training import run_job
from lidar_nav_envs.io import write_json
from lidar_nav_envs.progress import progress_bar
from lidar_nav_envs.rl import AgentConfig

EXPERIMENT_RECORD = "experiment.json"
"""What an experiment folder records of the run: its setups (with their encoder specs), encoder
setups, seeds, base config and where it ran."""


def run_experiment(
    out: str | os.PathLike,
    *,
    setups: dict[str, dict[str, Any]] | None = None,
    encoder_setups: Sequence[EncoderSetup] = (),
    seeds: Sequence[int] = (0, 1, 2),
    base: AgentConfig | None = None,
    workers: int = 1,
    ray_address: str | None = None,
    storage: str | None = None,
    retries: int = DEFAULT_RETRIES,
    progress: bool = True,
    device: str = "auto",
    gpus_per_job: float | None = None,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    trust_pickle: bool = False,
) -> dict[str, Any]:
    """Plan, run (skipping finished jobs, resuming the others) and report the experiment.

    ``setups``: named setups (:data:`~lidar_nav_envs.experiment.SETUPS`-like overrides of
    ``base``; default: those of :data:`~lidar_nav_envs.experiment.DEFAULT_SETUPS`, ``{}`` for
    none);
    ``encoder_setups``: setups of one's own encoders, each trained with its learned
    pole-blind control beside ``setups`` (:class:`~lidar_nav_envs.experiment.EncoderSetup`);
    ``experiment.json`` records each one's encoder spec, and a setup that ``out`` holds
    trained on another encoder is refused (``ValueError``) before anything runs.
    Jobs run in this process, ``workers`` processes or on the Ray cluster at ``ray_address``
    (:func:`lidar_nav_envs.cluster.run_jobs`, ``retries`` for dead workers); ``storage``:
    where the runs train (default: ``out``; see :mod:`lidar_nav_envs.experiment`);
    ``device``: the networks' torch device in every job (``"auto"``: a GPU where one is seen);
    ``gpus_per_job``: GPUs each Ray task asks for (default: 1 where ``device`` names a CUDA
    GPU, else 0; Ray hides the GPUs from jobs that ask for none, so ``"auto"`` trains on
    their CPUs unless this is set);
    ``on_result(summary)``: called with each job's summary (setup, seeds, final success
    rates) as the job ends, in the order they end; ``trust_pickle``: stable-baselines3 seeds
    stopped mid-run resume from their pickled files (:func:`lidar_nav_envs.rl.train_agent`;
    without it such a seed is refused by name).
    """
    out = Path(out)
    if setups is None:
        setups = {name: SETUPS[name] for name in DEFAULT_SETUPS}
    setups = with_encoder_setups(setups, encoder_setups)
    if not setups:
        raise ValueError("the experiment names no setup: give setups and/or encoder_setups")
    base = base or AgentConfig()
    jobs = plan(setups, seeds, base, out, device=device, storage=storage, trust_pickle=trust_pickle)
    _refuse_another_encoder(jobs, out / EXPERIMENT_RECORD)
    todo = [job for job in jobs if not finished(job)]
    if gpus_per_job is None:
        gpus_per_job = 1.0 if device.startswith("cuda") else 0.0
    outputs = run_jobs(  # checks a Ray address at once, before anything is written
        run_job,
        todo,
        workers=workers,
        ray_address=ray_address,
        retries=retries,
        out=out,
        gpus_per_job=gpus_per_job,
    )
    write_json(
        out / EXPERIMENT_RECORD,
        {
            "setups": setups,
            "encoder_setups": {
                setup.name: {"encoder": setup.encoder, "control": setup.control}
                for setup in encoder_setups
            },
            "seeds": list(seeds),
            "base": json.loads(json.dumps(asdict(base))),
            "workers": workers,
            "ray_address": ray_address,
            "storage": jobs[0].storage if jobs and jobs[0].storage else None,
            # the driver's; each seed's config.json lists the machines that trained it
            "machine": machine_record(precision=base.encoder_precision),
        },
    )
    bar = (
        progress_bar(
            len(jobs),
            initial=len(jobs) - len(todo),
            description="experiment jobs",
            unit="job",
        )
        if progress
        else None
    )

    def on_done(output: JobOutput) -> None:
        report(jobs, out)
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
    return report(jobs, out)


def _refuse_another_encoder(jobs: Sequence[Job], record: Path) -> None:
    """Refuse a setup that the experiment folder holds trained on another encoder (its record
    ``experiment.json`` or a seed's ``config.json`` says which), before anything runs."""
    recorded = json.loads(record.read_text()).get("setups", {}) if record.exists() else {}
    for job in jobs:
        earlier: dict[Path, Any] = {}
        if job.setup in recorded:
            earlier[record] = recorded[job.setup]
        for folder in job.seed_dirs:
            if (Path(folder) / "config.json").is_file():
                path = Path(folder) / "config.json"
                earlier[path] = json.loads(path.read_text())
        for where, fields in earlier.items():
            encoder = fields.get("encoder", job.config.encoder)
            if encoder != job.config.encoder:
                raise ValueError(
                    f"the setup {job.setup!r} in {record.parent} was trained on the encoder "
                    f"{encoder!r} ({where}), not {job.config.encoder!r}: give this one another "
                    "setup name or another experiment folder"
                )
