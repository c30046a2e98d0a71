"""The paper's reinforcement-learning experiment: several setups x seeds, one figure.

Each setup is an :class:`~lidar_nav_envs.rl.AgentConfig` template; every (setup, seed) pair
has its own run folder (``<out>/<setup>/seed-<k>``: config, evaluations, references, learning
curve). On the fast engine the seeds of a setup train together as one task (a *stack*, whose
engine state lives in ``<out>/<setup>/engine-seeds-<k1>-<k2>...``); on stable-baselines3 each
seed is a task. An interrupted experiment resumes every task from its checkpoint; seeds added
later form a new stack. Tasks run in this process, in parallel worker processes on one machine,
or as Ray tasks when a Ray address is given (:func:`lidar_nav_envs.cluster.run_tasks`; the same
task function either way).

Where the runs train: in a storage (``storage``, a :class:`~lidar_nav_envs.storage.Storage`:
a folder every node sees, or an object store URL), at the same places under it as in ``<out>``;
by default the storage is ``<out>`` itself. Each task sends every seed's small files
(:data:`SEED_FILES`, and a stack's ``engine.json``) back to the driver, which writes them into
``<out>`` as tasks finish; the report reads ``<out>`` alone. Models, replay buffers and engine
checkpoints stay in the storage. A re-run skips the tasks whose seeds ``<out>`` shows finished.

Outputs in ``<out>``: ``curves.csv`` (setup, seed, epoch, steps, reward, success), ``curves.png``
(mean reward per epoch with the min-max band across seeds, as the paper's figure, and the
reference agents' levels), ``summary.md`` / ``summary.json`` (per setup: epochs until solved,
final reward, forgetting drops after first solving), ``experiment.json`` (what was run).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs import plotting
from lidar_nav_envs._validation import refuse_renamed
from lidar_nav_envs.cluster import DEFAULT_RETRIES, TaskOutput, folder_files, run_tasks
from lidar_nav_envs.io import read_csv_rows, write_csv_rows, write_json, write_text
from lidar_nav_envs.progress import progress_bar
from lidar_nav_envs.rl import AgentConfig
from lidar_nav_envs.storage import Storage

SOLVED_SUCCESS = 0.9
"""An epoch counts as solved when the evaluation success rate reaches this."""

SEED_FILES = ("config.json", "evaluations.csv", "references.json", "learning_curve.png")
"""What a task sends back of each seed's run folder (into ``<out>/<setup>/seed-<k>/``)."""

ENGINE_RECORD = "engine.json"
"""What a task sends back of a stack's engine folder (where the driver finds its stacks)."""

LATE_EPOCHS = 5
"""The summary's *late success*: a seed's mean success over its last this many epochs (less
noisy than the last evaluation alone, whose standard error is about 0.1 on 20 episodes)."""

PAPER_SETUPS: dict[str, dict[str, Any]] = {
    # the fast engine has no end-to-end encoder: stable-baselines3 trains this one
    "no-pretraining": {"observation": "range-encoder", "encoder": None, "engine": "sb3"},
    "range-vae": {"observation": "latent", "encoder": "range-vae-simple-k16"},
    "image-vae": {"observation": "latent", "encoder": "image-vae-simple-k16"},
    "image-beta-vae": {"observation": "latent", "encoder": "image-vae-simple-k16-beta3"},
    "oracle-observation": {"observation": "oracle", "encoder": None},
}
"""The paper's four setups plus the privileged-state ceiling."""

POLE_ENCODER = "range-vae-simple-k16-small-objects-x20"
"""The bundled encoder whose latent carries the target pole (a weighted likelihood)."""

EXTRA_SETUPS: dict[str, dict[str, Any]] = {
    "range-vae-small-objects": {"observation": "latent", "encoder": POLE_ENCODER},
    "learned-pole-blind": {
        "observation": "latent",
        "encoder": POLE_ENCODER,
        "target_in_scan": False,
    },
}
"""Beyond the paper: the latent of an encoder that carries the pole, and the same agent on
scans without the target pole (the learned pole-blind control: what exploring the room alone
achieves)."""

SETUPS: dict[str, dict[str, Any]] = {**PAPER_SETUPS, **EXTRA_SETUPS}
"""Every named setup (``lidar-nav experiment --setups``)."""

LEARNED_CONTROL = "learned-pole-blind"
"""The setup every other one is compared with, where an experiment has it."""

RENAMED_SETUPS: dict[str, str] = {"raw-vae": "range-vae"}
"""Setup names used before 0.1.0 -> their names; an old one is refused with the new name."""


@dataclass(frozen=True)
class Task:
    """One training task: the seeds of a setup trained together (fast engine) or one seed.

    ``run_dir``: the engine's folder of a stack, or the seed's own folder; ``seed_dirs``: each
    seed's run folder, in the order of ``seeds`` (both in the driver's folder ``out``, where
    the task's small files land); ``storage``: where the task trains, at the same places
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
        """The task's run folder relative to ``out``, e.g. ``oracle/engine-seeds-0-1``."""
        return self.relative(self.run_dir)

    def relative(self, folder: str) -> str:
        """``folder`` (one of the task's) relative to the driver's folder."""
        return Path(folder).relative_to(self.driver_folder).as_posix()


def _run_task(task: Task) -> TaskOutput:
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


def finished(task: Task) -> bool:
    """Whether the driver's folder shows every seed of ``task`` trained to its budget (the same
    run, its last evaluation at ``total_steps`` or beyond)."""
    from lidar_nav_envs.rl import holds_this_run

    for seed, folder in zip(task.seeds, task.seed_dirs, strict=True):
        rows = read_csv_rows(Path(folder) / "evaluations.csv")
        if not holds_this_run(replace(task.config, seed=seed), folder) or not rows:
            return False
        if int(rows[-1]["steps"]) < task.config.total_steps:
            return False
    return True


def setup_config(base: AgentConfig, overrides: dict[str, Any]) -> AgentConfig:
    """``base`` with a setup's fields; a setup that trains its encoder end to end runs on
    stable-baselines3 (the fast engine has no end-to-end encoder) unless it names an engine."""
    from lidar_nav_envs.rl import END_TO_END_ENCODERS

    if overrides.get("observation", base.observation) in END_TO_END_ENCODERS:
        overrides = {"engine": "sb3", **overrides}
    return replace(base, **overrides)


def stack_folder(folder: Path, seeds: Sequence[int]) -> Path:
    """The engine's folder of the stack of ``seeds`` in a setup's folder."""
    return folder / ("engine-seeds-" + "-".join(str(s) for s in seeds))


def _stacks(folder: Path, seeds: Sequence[int]) -> list[tuple[int, ...]]:
    """The stacks of a setup: those begun in ``folder`` that hold any of ``seeds`` (resumed
    whole), then one new stack of the seeds that none of them holds."""
    stacks: list[tuple[int, ...]] = []
    for record in sorted(folder.glob("engine-seeds-*/engine.json")):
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
) -> list[Task]:
    """The tasks of the experiment; a setup's fields override ``base``.

    A fast-engine setup is one task per stack of seeds (see :func:`_stacks`), a
    stable-baselines3 setup one task per seed. ``storage``: where they train (default:
    ``out``); ``trust_pickle``: see :class:`Task`.
    """
    out = Path(out).absolute()
    where = Storage(storage).uri if storage else ""
    tasks = []
    for name, overrides in setups.items():
        refuse_renamed("the setup", name, RENAMED_SETUPS)
        config = setup_config(base, overrides)
        folder = out / name
        groups = _stacks(folder, seeds) if config.engine == "fast" else [(int(s),) for s in seeds]
        for group in groups:
            seed_dirs = tuple(str(folder / f"seed-{s}") for s in group)
            run_dir = str(stack_folder(folder, group)) if config.engine == "fast" else seed_dirs[0]
            tasks.append(
                Task(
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
    return tasks


def _seed_folders(tasks: Sequence[Task]) -> list[tuple[str, int, Path]]:
    """``(setup, seed, run folder)`` of every seed of the tasks."""
    return [
        (task.setup, seed, Path(folder))
        for task in tasks
        for seed, folder in zip(task.seeds, task.seed_dirs, strict=True)
    ]


def _curves(tasks: Sequence[Task]) -> list[dict[str, Any]]:
    rows = []
    for setup, seed, folder in _seed_folders(tasks):
        for row in read_csv_rows(folder / "evaluations.csv"):  # [] where the seed has none
            rows.append(
                {
                    "setup": setup,
                    "seed": seed,
                    "epoch": int(row["epoch"]),
                    "steps": int(row["steps"]),
                    "mean_reward": float(row["mean_reward"]),
                    "success_rate": float(row["success_rate"]),
                }
            )
    return rows


def summarize_setup(
    success_by_seed: list[list[float]],
    rewards_by_seed: list[list[float]],
    threshold: float = SOLVED_SUCCESS,
) -> dict[str, Any]:
    """Per-seed epochs until solved, final reward and success, late success (the mean of the
    last :data:`LATE_EPOCHS` epochs) and forgetting drops, with their means.

    A seed is *solved* at its first epoch with success >= ``threshold``; a *forgetting drop*
    is an epoch after that whose success falls below ``threshold`` following an epoch at or
    above it (each fall counts once).
    """
    solved_at, drops, final = [], [], []
    for success, rewards in zip(success_by_seed, rewards_by_seed, strict=True):
        first = next((i + 1 for i, s in enumerate(success) if s >= threshold), None)
        solved_at.append(first)
        count = 0
        if first is not None:
            for previous, current in zip(success[first - 1 :], success[first:], strict=False):
                count += previous >= threshold > current
        drops.append(count)
        final.append(rewards[-1] if rewards else math.nan)
    solved = [s for s in solved_at if s is not None]
    final_success = [success[-1] for success in success_by_seed if success]
    late_success = [float(np.mean(s[-LATE_EPOCHS:])) for s in success_by_seed if s]
    return {
        "seeds": len(success_by_seed),
        "seeds_solved": len(solved),
        "epochs_until_solved": solved_at,
        "mean_epochs_until_solved": float(np.mean(solved)) if solved else None,
        "final_reward_mean": float(np.mean(final)) if final else math.nan,
        "final_reward_min": float(np.min(final)) if final else math.nan,
        "final_reward_max": float(np.max(final)) if final else math.nan,
        "final_success": final_success,
        "final_success_mean": float(np.mean(final_success)) if final_success else math.nan,
        "late_success": late_success,
        "late_success_mean": float(np.mean(late_success)) if late_success else math.nan,
        "forgetting_drops": drops,
    }


SuccessCurves = dict[int, dict[int, float]]
"""``{seed: {env steps: success rate}}`` of one setup."""


def success_by_seed(rows: Sequence[dict[str, Any]], setup: str) -> SuccessCurves:
    """One setup's success curves from ``curves.csv``-like rows (numbers, not strings)."""
    curves: SuccessCurves = {}
    for r in rows:
        if r["setup"] == setup:
            curves.setdefault(int(r["seed"]), {})[int(r["steps"])] = float(r["success_rate"])
    return curves


def late_success_test(a: SuccessCurves, b: SuccessCurves, steps: Sequence[int]) -> dict[str, Any]:
    """Per seed of ``a`` and of ``b`` the mean success at the env-step counts ``steps`` (seeds
    without all of them left out), and Welch's t-test of ``a``'s against ``b``'s across seeds
    (NaN with fewer than two seeds)."""
    from lidar_nav_envs.encoder_eval.stats import welch_t_test

    def late(curves: SuccessCurves) -> list[float]:
        return [
            float(np.mean([curve[n] for n in steps]))
            for curve in curves.values()
            if all(n in curve for n in steps)
        ]

    first, second = late(a), late(b)
    test = welch_t_test(first, second)
    return {
        "steps": list(steps),
        "a_late_success": first,
        "b_late_success": second,
        "difference": test.mean_a - test.mean_b,
        "welch_p": test.p,
    }


def against_control(
    rows: list[dict[str, Any]], setup: str, control: str = LEARNED_CONTROL
) -> dict[str, Any]:
    """A setup's late success against the learned control's at the same env steps.

    Per seed of either setup: the mean success over the env-step counts of the setup's last
    :data:`LATE_EPOCHS` epochs (the control's evaluations at those counts, so a shorter budget
    is compared with the control at that budget); then Welch's t-test across seeds
    (:func:`late_success_test`).
    """
    mine = success_by_seed(rows, setup)
    steps = sorted({n for curve in mine.values() for n in curve})[-LATE_EPOCHS:]
    test = late_success_test(mine, success_by_seed(rows, control), steps)
    return {
        "steps": steps,
        "setup_late_success": test["a_late_success"],
        "control_late_success": test["b_late_success"],
        "difference": test["difference"],
        "welch_p": test["welch_p"],
    }


def report(tasks: Sequence[Task], out: Path, *, title: str = "") -> dict[str, Any]:
    """Write curves.csv, curves.png, summary.md/json from the runs' evaluation logs."""
    rows = _curves(tasks)
    write_csv_rows(
        out / "curves.csv", rows, ["setup", "seed", "epoch", "steps", "mean_reward", "success_rate"]
    )
    setups = list(dict.fromkeys(task.setup for task in tasks))
    summary: dict[str, Any] = {}
    for setup in setups:
        seeds = sorted({r["seed"] for r in rows if r["setup"] == setup})
        per_seed = [
            [r for r in rows if r["setup"] == setup and r["seed"] == seed] for seed in seeds
        ]
        per_seed = [sorted(p, key=lambda r: r["epoch"]) for p in per_seed]
        summary[setup] = summarize_setup(
            [[r["success_rate"] for r in p] for p in per_seed],
            [[r["mean_reward"] for r in p] for p in per_seed],
        )
    if LEARNED_CONTROL in summary:
        for setup in setups:
            if setup != LEARNED_CONTROL and setup in summary:
                summary[setup]["against_learned_control"] = against_control(rows, setup)
    references = {}
    for _, _, folder in _seed_folders(tasks):
        path = folder / "references.json"
        if path.exists():
            references = json.loads(path.read_text())
            break
    write_json(
        out / "summary.json",
        {"summary": summary, "references": references, "solved_success": SOLVED_SUCCESS},
    )
    write_text(out / "summary.md", _summary_markdown(summary, references, tasks))
    if not title and tasks:
        config = tasks[0].config
        title = config.env_id + (", pole position observed" if config.goal_in_observation else "")
    _plot(rows, setups, references, out / "curves.png", title)
    return summary


def _summary_markdown(
    summary: dict[str, Any], references: dict[str, Any], tasks: Sequence[Task]
) -> str:
    base = tasks[0].config if tasks else None
    steps = {task.setup: task.config.total_steps for task in tasks}
    engines = {task.setup: task.config.engine for task in tasks}
    lines = [
        "| setup | engine | steps per seed | seeds solved | epochs until solved (per seed) | "
        "final success (per seed) | late success mean (per seed) | final reward mean [min, max] "
        "| forgetting drops (per seed) |",
        "|---|---|---:|---:|---|---|---|---|---|",
    ]
    for setup, s in summary.items():
        epochs = ", ".join("-" if e is None else str(e) for e in s["epochs_until_solved"])
        lines.append(
            f"| {setup} | {engines.get(setup, '')} | {steps.get(setup, 0):,} | "
            f"{s['seeds_solved']}/{s['seeds']} | {epochs} | "
            f"{', '.join(f'{x:.2f}' for x in s['final_success'])} | "
            f"{s['late_success_mean']:.2f} ({', '.join(f'{x:.2f}' for x in s['late_success'])}) | "
            f"{s['final_reward_mean']:+.2f} [{s['final_reward_min']:+.2f}, "
            f"{s['final_reward_max']:+.2f}] | {', '.join(str(d) for d in s['forgetting_drops'])} |"
        )
    compared = {
        k: s["against_learned_control"]
        for k, s in summary.items()
        if "against_learned_control" in s
    }
    if compared:
        lines += [
            "",
            f"Late success against the learned pole-blind control ({LEARNED_CONTROL}: the same "
            "agent on scans without the target pole) at the same env steps, Welch's t-test "
            "across seeds: "
            + "; ".join(
                f"{name} {c['difference']:+.2f} (p = {c['welch_p']:.3g}, at "
                f"{c['steps'][0]:,}-{c['steps'][-1]:,} steps)"
                for name, c in compared.items()
                if c["steps"]
            )
            + ".",
        ]
    if references:
        lines += [
            "",
            "Reference agents on the same evaluation episodes: "
            + ", ".join(
                f"{name} success {ref['success_rate']:.2f} (reward {ref['mean_reward']:+.2f})"
                for name, ref in references.items()
            )
            + ".",
        ]
    if base is not None:
        lines += [
            "",
            f"Solved: evaluation success >= {SOLVED_SUCCESS} ({base.eval_episodes} "
            f"seeded episodes); an epoch is {base.epoch_steps} environment steps; late success: "
            f"the mean success of a seed's last {LATE_EPOCHS} epochs. "
            + (
                "Every setup also observed the pole position (goal_in_observation)."
                if base.goal_in_observation
                else "The setups observe their input alone (as in the paper)."
            ),
        ]
    return "\n".join(lines) + "\n"


def _plot(rows, setups, references, path: Path, title: str) -> None:
    if not plotting.plotting_available():
        return
    figure, axis = plotting.new_figure(figsize=(7.0, 4.2), dpi=120)
    for setup in setups:
        mine = [r for r in rows if r["setup"] == setup]
        if not mine:
            continue
        epochs = sorted({r["epoch"] for r in mine})
        values = [[r["mean_reward"] for r in mine if r["epoch"] == e] for e in epochs]
        mean = [float(np.mean(v)) for v in values]
        line = axis.plot(epochs, mean, label=f"{setup} ({len({r['seed'] for r in mine})} seeds)")
        axis.fill_between(
            epochs,
            [min(v) for v in values],
            [max(v) for v in values],
            color=line[0].get_color(),
            alpha=0.2,
        )
    for name, ref in references.items():
        axis.axhline(ref["mean_reward"], color="gray", linestyle=":", linewidth=1)
        axis.annotate(
            name,
            (1, ref["mean_reward"]),
            fontsize=7,
            color="gray",
            xytext=(2, 2),
            textcoords="offset points",
        )
    axis.set_xlabel("epoch")
    axis.set_ylabel("mean reward (seeded evaluation episodes)")
    axis.set_ylim(-1.05, 1.05)
    axis.set_title(
        "TD3 reward over epochs: mean and min-max over seeds" + (f"\n{title}" if title else "")
    )
    axis.legend(fontsize=7, loc="lower right")
    axis.grid(alpha=0.3)
    figure.tight_layout()
    plotting.save_figure(path, figure)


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
    where the runs train (default: ``out``; see the module docstring);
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
        _run_task,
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
