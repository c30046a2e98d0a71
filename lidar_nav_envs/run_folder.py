"""Run folders of the training jobs: open a new one, or resume one that holds the same run.

A run folder holds ``config.json`` (the job's configuration as JSON) beside whatever the job
writes. :func:`open_run_folder` is the one check both trainers (TD3 agents in
:mod:`lidar_nav_envs.rl`, VAEs in :mod:`lidar_nav_envs.vae_training`) make before they train:

- a new run needs a new or empty folder (so a typo cannot train over another run);
- a resumed run needs a folder whose ``config.json`` describes the same run: the same record,
  compared through the job's ``identity`` (which may upgrade old spellings of names), except for
  the budget fields ``may_change`` (a resumed run may train on to a new budget).

Where the job gives its ``machine`` (:func:`lidar_nav_envs._runtime.machine_record`),
``config.json`` also lists under ``machines`` what ran each session (started or resumed) on a
machine unlike the last; that list is no part of the run's identity.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Any

from lidar_nav_envs._runtime import machines_after
from lidar_nav_envs.io import write_json

CONFIG_FILE = "config.json"
"""The file of a run folder that records its configuration."""

MACHINES = "machines"
"""The key of ``config.json`` listing the machine records of the sessions that trained the run."""

Identity = Callable[[dict[str, Any]], dict[str, Any]]
"""``identity(record) -> dict``: the part of a record that says which run it is."""


class RunFolderError(ValueError):
    """A run folder does not fit the requested run (the message says how, and what to do)."""


def _as_json(record: dict[str, Any]) -> dict[str, Any]:
    """``record`` as it reads back from JSON (tuples become lists)."""
    return json.loads(json.dumps(record))


def _same_run(
    recorded: dict[str, Any],
    wanted: dict[str, Any],
    identity: Identity,
    may_change: Collection[str],
) -> bool:
    def fixed(record: dict[str, Any]) -> dict[str, Any]:
        described = {k: v for k, v in record.items() if k != MACHINES}
        return {k: v for k, v in identity(described).items() if k not in may_change}

    expected = fixed(wanted)
    try:
        return fixed(recorded) == expected
    except (KeyError, TypeError, AttributeError):  # a record of another kind of run
        return False


def read_record(run_dir: str | os.PathLike, *, error: type[Exception] = RunFolderError) -> dict:
    """The ``config.json`` of a run folder; ``error`` when it is missing or not JSON."""
    path = Path(run_dir) / CONFIG_FILE
    if not path.exists():
        raise error(f"nothing to resume in {run_dir}: no {CONFIG_FILE} (start a new run instead)")
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as failure:
        raise error(
            f"{path} is not a readable run record ({failure}); delete the run folder to start over"
        ) from failure


def holds_run(
    run_dir: str | os.PathLike,
    record: dict[str, Any],
    *,
    identity: Identity = dict,
    may_change: Collection[str] = (),
) -> bool:
    """Whether ``run_dir`` holds the run that ``record`` describes (so it can be resumed)."""
    try:
        recorded = read_record(run_dir)
    except RunFolderError:
        return False
    return _same_run(recorded, _as_json(record), identity, may_change)


def open_run_folder(
    run_dir: str | os.PathLike,
    record: dict[str, Any],
    *,
    resume: bool,
    identity: Identity = dict,
    may_change: Collection[str] = (),
    error: type[Exception] = RunFolderError,
    machine: dict[str, Any] | None = None,
) -> Path:
    """Open a new run folder or resume one, refusing a folder that holds another configuration.

    Args:
        run_dir: the folder (created with its parents where needed).
        record: the run's configuration, JSON-serialisable; written as ``config.json``.
        resume: continue the run in ``run_dir`` (its ``config.json`` must describe this run);
            otherwise ``run_dir`` must be new or empty.
        identity: the part of a record that must match on resume (default: all of it).
        may_change: fields of ``identity(record)`` a resumed run may change (its budget).
        error: the exception type raised (a ``ValueError`` subclass of the calling job).
        machine: this session's machine record, appended to the record's ``machines`` (those
            of the earlier sessions of a resumed run are kept).

    Returns:
        ``run_dir`` as a ``Path``, with ``config.json`` holding ``record``.
    """
    run_dir = Path(run_dir)
    wanted = _as_json(record)
    recorded: dict[str, Any] = {}
    if resume:
        recorded = read_record(run_dir, error=error)
        if not _same_run(recorded, wanted, identity, may_change):
            budget = f" (only {tuple(may_change)} may change on resume)" if may_change else ""
            raise error(
                f"{run_dir} holds a run with another configuration{budget}: resume it with its "
                f"own configuration or choose a new folder; recorded: {recorded}"
            )
    elif run_dir.exists() and any(run_dir.iterdir()):
        raise error(
            f"{run_dir} is not empty: pass resume=True (--resume) to continue that run, or "
            "choose a new folder"
        )
    if machine is not None:
        wanted[MACHINES] = machines_after(recorded.get(MACHINES), _as_json(machine))
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json(run_dir / CONFIG_FILE, wanted)
    return run_dir


__all__ = [
    "CONFIG_FILE",
    "MACHINES",
    "RunFolderError",
    "holds_run",
    "open_run_folder",
    "read_record",
]
