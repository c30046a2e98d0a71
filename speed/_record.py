"""What every speed script records beside its figures: machine, command line, date; atomic writes.

The scripts in this folder import it as a sibling module: run them from the repository root as
``python speed/<script>.py`` (Python puts the script's folder first on ``sys.path``); they use the
installed ``lidar_nav_envs`` (``pip install -e .``), not the source tree by path.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from lidar_nav_envs._runtime import (
    OPT_OUT_VARIABLE,
    cpu_description,
    fast_environment,
    machine_record,
)
from lidar_nav_envs.io import write_json, write_text

ROOT = Path(__file__).resolve().parents[1]


def machine() -> str:
    """CPU model, core count and Python version (the tables' line; the JSON holds the whole
    :func:`lidar_nav_envs._runtime.machine_record`)."""
    cpu = cpu_description()["model"]
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def command_line(script: str) -> str:
    """``python <script relative to the repository> <arguments>`` of the running benchmark."""
    return "python " + " ".join(
        shlex.quote(a) for a in [os.path.relpath(script, ROOT), *sys.argv[1:]]
    )


def run_variant(
    script: str, name: str, options: dict, arguments: list[str], *, huge_pages: bool, jemalloc: bool
) -> dict | None:
    """Run ``script --worker <options as JSON> arguments...`` in a fresh process; its last line.

    Allocator settings only take effect when a process starts, so each variant of a speed
    script runs in its own process, with exactly these settings (``lidar-nav``'s own restart is
    switched off). ``None`` (and a line saying so) where jemalloc is asked for but not
    installed; a failed worker ends the script with its error."""
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("LD_PRELOAD", "MALLOC_CONF", "THP_MEM_ALLOC_ENABLE")
    }
    env[OPT_OUT_VARIABLE] = "0"
    env.update(fast_environment(huge_pages=huge_pages, jemalloc=jemalloc))
    if jemalloc and "LD_PRELOAD" not in env:
        print(f"{name}: skipped (libjemalloc.so.2 not installed)")
        return None
    command = [sys.executable, script, "--worker", json.dumps(options), *arguments]
    out = subprocess.run(command, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"{name}: the worker failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def round_ratios(rounds: list[dict[str, float]], numerator: str, denominator: str) -> str:
    """``numerator / denominator`` in every round that measured both, comma-separated (the
    per-round speed-ups that a shared machine leaves comparable)."""
    return ", ".join(
        f"{row[numerator] / row[denominator]:.2f}"
        for row in rounds
        if numerator in row and denominator in row
    )


def publish(table: str, output: str | os.PathLike | None, command: str, **figures: Any) -> None:
    """Print ``table``; unless ``output`` is ``None`` (a quick run), also write it with
    ``figures`` (:func:`write_results`)."""
    print("\n" + table)
    if output is not None:
        write_results(output, table, command, **figures)


def write_results(output: str | os.PathLike, table: str, command: str, **figures: Any) -> None:
    """``<output>.md`` (the table) and ``<output>.json`` (date, machine, command, figures)."""
    output = Path(output)
    write_text(output.with_suffix(".md"), table)
    write_json(
        output.with_suffix(".json"),
        {
            "date": dt.date.today().isoformat(),
            "machine": machine_record(),
            "command": command,
            **figures,
        },
    )
    print(f"written to {output}.md and .json")
