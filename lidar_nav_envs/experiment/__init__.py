"""The paper's reinforcement-learning experiment: several setups x seeds, one figure.

Each setup is an :class:`~lidar_nav_envs.rl.AgentConfig` template: a bundled one
(:data:`SETUPS`), or a setup of one's own encoder (:class:`EncoderSetup`, trained with its own
learned pole-blind control ``NAME-pole-blind``); every (setup, seed) pair
has its own run folder (``<out>/<setup>/seed-<k>``: config, evaluations, references, learning
curve). On the batched engine the seeds of a setup train together as one job (a *stack*, whose
engine state lives in ``<out>/<setup>/engine-seeds-<k1>-<k2>...``); on stable-baselines3 each
seed is a job. An interrupted experiment resumes every job from its checkpoint; seeds added
later form a new stack. Jobs run in this process, in parallel worker processes on one machine,
or as Ray tasks when a Ray address is given (:func:`lidar_nav_envs.cluster.run_jobs`; the same
job function either way).

Where the runs train: in a storage (``storage``, a :class:`~lidar_nav_envs.storage.Storage`:
a folder every node sees, or an object store URL), at the same places under it as in ``<out>``;
by default the storage is ``<out>`` itself. Each job sends every seed's small files
(:data:`SEED_FILES`, and a stack's ``engine.json``) back to the driver, which writes them into
``<out>`` as jobs finish; the report reads ``<out>`` alone. Models, replay buffers and engine
checkpoints stay in the storage. A re-run skips the jobs whose seeds ``<out>`` shows finished.

Outputs in ``<out>``: ``curves.csv`` (setup, seed, epoch, steps, reward, success), ``curves.png``
(mean reward per epoch with the min-max band across seeds, as the paper's figure, and the
reference agents' levels), ``summary.md`` / ``summary.json`` (per setup: epochs until solved,
final reward, forgetting drops after first solving, late success against the setup's learned
pole-blind control), ``experiment.json`` (what was run, with every setup's encoder spec).

The modules, in the order a run uses them:

- :mod:`~lidar_nav_envs.experiment.setups`: the named setups, setups of one's own encoders
  and their controls, and how one overrides the base agent config;
- :mod:`~lidar_nav_envs.experiment.jobs`: the plan (:class:`Job`, stacks of seeds, which
  jobs are finished);
- :mod:`~lidar_nav_envs.experiment.training`: :func:`run_job`, training one job in a worker;
- :mod:`~lidar_nav_envs.experiment.reporting`: per-setup summaries, ``curves.csv``,
  ``curves.png``, ``summary.md`` / ``summary.json``;
- :mod:`~lidar_nav_envs.experiment.run`: :func:`run_experiment`, the steps above in order.
"""

from __future__ import annotations

from lidar_nav_envs.experiment.jobs import ENGINE_RECORD, Job, finished, plan, stack_folder
from lidar_nav_envs.experiment.reporting import (
    LATE_EPOCHS,
    SOLVED_SUCCESS,
    SuccessCurves,
    against_control,
    late_success_test,
    report,
    success_by_seed,
    summarize_setup,
)
from lidar_nav_envs.experiment.run import EXPERIMENT_RECORD, run_experiment
from lidar_nav_envs.experiment.setups import (
    CONTROL_SUFFIX,
    DEFAULT_SETUPS,
    EXTRA_SETUPS,
    IMAGE_POLE_ENCODER,
    LEARNED_CONTROL,
    PAPER_SETUPS,
    POLE_ENCODER,
    RENAMED_SETUPS,
    SETUPS,
    EncoderSetup,
    control_of,
    pole_blind_control,
    setup_config,
    with_encoder_setups,
)
from lidar_nav_envs.experiment.training import SEED_FILES, run_job

__all__ = [
    "CONTROL_SUFFIX",
    "DEFAULT_SETUPS",
    "ENGINE_RECORD",
    "EXPERIMENT_RECORD",
    "EXTRA_SETUPS",
    "IMAGE_POLE_ENCODER",
    "LATE_EPOCHS",
    "LEARNED_CONTROL",
    "PAPER_SETUPS",
    "POLE_ENCODER",
    "RENAMED_SETUPS",
    "SEED_FILES",
    "SETUPS",
    "SOLVED_SUCCESS",
    "EncoderSetup",
    "Job",
    "SuccessCurves",
    "against_control",
    "control_of",
    "finished",
    "late_success_test",
    "plan",
    "pole_blind_control",
    "report",
    "run_experiment",
    "run_job",
    "setup_config",
    "stack_folder",
    "success_by_seed",
    "summarize_setup",
    "with_encoder_setups",
]
