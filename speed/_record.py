"""What every speed script records beside its figures: machine, command line, date; atomic writes.

The scripts in this folder import it as a sibling module: run them from the repository root as
``python speed/<script>.py`` (Python puts the script's folder first on ``sys.path``); they use the
installed ``lidar_nav_envs`` (``pip install -e .``), not the source tree by path.
"""

from __future__ import annotations

import datetime as dt
import os
import platform
import shlex
import sys
from pathlib import Path
from typing import Any

from lidar_nav_envs.io import write_json, write_text

ROOT = Path(__file__).resolve().parents[1]


def machine() -> str:
    """CPU model, core count and Python version."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def command_line(script: str) -> str:
    """``python <script relative to the repository> <arguments>`` of the running benchmark."""
    return "python " + " ".join(
        shlex.quote(a) for a in [os.path.relpath(script, ROOT), *sys.argv[1:]]
    )


def write_results(output: str | os.PathLike, table: str, command: str, **figures: Any) -> None:
    """``<output>.md`` (the table) and ``<output>.json`` (date, machine, command, figures)."""
    output = Path(output)
    write_text(output.with_suffix(".md"), table)
    write_json(
        output.with_suffix(".json"),
        {"date": dt.date.today().isoformat(), "machine": machine(), "command": command, **figures},
    )
    print(f"written to {output}.md and .json")
