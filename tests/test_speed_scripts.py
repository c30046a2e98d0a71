"""The speed scripts in speed/: they run against the installed package, from any folder."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SPEED = Path(__file__).resolve().parents[1] / "speed"
SCRIPTS = sorted(path for path in SPEED.glob("*.py") if not path.name.startswith("_"))


def test_the_speed_scripts_are_there():
    assert {path.name for path in SCRIPTS} >= {"throughput.py", "long_run.py"}


@pytest.mark.parametrize("path", sorted(SPEED.glob("*.py")), ids=lambda p: p.name)
def test_no_speed_script_edits_sys_path(path):
    tree = ast.parse(path.read_text())
    edits = [
        node.lineno
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and node.attr == "path"
        and isinstance(node.value, ast.Name)
        and node.value.id == "sys"
    ]
    assert not edits, f"{path.name} touches sys.path at lines {edits}"


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_speed_script_starts_from_another_folder(path, tmp_path):
    """``python speed/<script>.py --help`` finds ``_record`` beside it and the installed
    package, whatever the working directory."""
    done = subprocess.run(
        [sys.executable, str(path), "--help"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "usage:" in done.stdout
