"""The batched engine's path: the seeds of one setup trained together by :mod:`lidar_nav_envs.td3`
(which this module hands the setup's envs, encoder, settings and run folders).

The training envs are the setup's native vector env where it has one (analytic backend,
``SimpleRoom-v0``/``ClutteredRoom-v0``, any observation), a ``SyncVectorEnv``
otherwise; evaluation always plays single envs. With sensor noise on, a run on the native env
differs from the same run on ``SyncVectorEnv`` (both reproducible; see
:func:`lidar_nav_envs.rl.envs.native_vector_env`).

torch and the engine are imported only when a run starts.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

from lidar_nav_envs.io import read_csv_rows, write_json
from lidar_nav_envs.rl.config import AgentConfig, TrainingRunError, open_run, recorded_config
from lidar_nav_envs.rl.envs import frozen_encoder, native_vector_env, scan_env
from lidar_nav_envs.rl.runs import RunResult, reference_levels, run_result, update_learning_curve


def train_with_engine(
    configs: list[AgentConfig],
    run_dir: Path,
    folders: list[Path],
    resume: bool,
    progress: bool,
    device: str,
) -> list[RunResult]:
    """The batched engine on the seeds of ``configs`` (one setup) on ``torch_threads`` torch
    threads (the caller's count again afterwards); see :func:`lidar_nav_envs.rl.train_agents`."""
    from lidar_nav_envs._runtime import resolve_device, torch_threads_set
    from lidar_nav_envs.td3 import EngineRunError, Schedule, TD3Config, train_seeds

    config = configs[0]
    with torch_threads_set(config.torch_threads):
        # the encoder first: one that does not load is refused before any folder is written
        encoder = frozen_encoder(config)
        for c, folder in zip(configs, folders, strict=True):
            open_run(c, folder, resume=resume)
        references = reference_levels(config, folders[0])
        for folder in folders[1:]:
            if not (folder / "references.json").exists():
                write_json(folder / "references.json", references)
        folder_of = {c.seed: f for c, f in zip(configs, folders, strict=True)}

        def on_evaluation(seed: int, rows: list[dict[str, Any]]) -> None:
            update_learning_curve(config, folder_of[seed], rows, references)

        setup = {k: v for k, v in recorded_config(config).items() if k != "seed"}
        try:
            engine = train_seeds(
                lambda: scan_env(config),
                run_dir,
                seeds=[c.seed for c in configs],
                td3=shared_fields(TD3Config, config),
                schedule=shared_fields(Schedule, config),
                encoder=encoder,
                encoder_precision=config.encoder_precision,
                resume=resume,
                device=resolve_device(device),
                progress=progress,
                description={"agent": setup},
                seed_folders=folders,
                on_evaluation=on_evaluation,
                make_vector_env=native_vector_env(config),
            )
        except EngineRunError as error:
            raise TrainingRunError(str(error)) from error
        return [
            run_result(
                folder,
                read_csv_rows(folder / "evaluations.csv"),
                steps=engine.steps,
                references=references,
                steps_per_second=engine.steps_per_second,
            )
            for folder in folders
        ]


def shared_fields(cls: type, config: AgentConfig) -> Any:
    """A ``cls`` (the engine's TD3Config or Schedule) holding ``config``'s values of the fields
    both have; its own defaults for the rest."""
    names = {f.name for f in fields(cls)} & {f.name for f in fields(AgentConfig)}
    return cls(**{name: getattr(config, name) for name in names})
