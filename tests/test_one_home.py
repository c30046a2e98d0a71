"""One implementation of each shared step: progress bars, figures, seed streams."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import lidar_nav_envs
from lidar_nav_envs import seeds

ROOT = Path(lidar_nav_envs.__file__).parents[1]
MODULES = sorted(
    p
    for folder in ("lidar_nav_envs", "wrappers", "pretrained")
    for p in (ROOT / folder).rglob("*.py")
    if p.name not in ("progress.py", "plotting.py", "seeds.py")
)
SALTS = {
    value
    for name, value in vars(seeds).items()
    if name.isupper() and isinstance(value, int) and value >= 0x100
}


def _imports_and_calls(tree: ast.AST) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            names.add(f"{node.value.id}.{node.attr}")
    return names


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(ROOT)))
def test_shared_steps_have_one_home(path):
    tree = ast.parse(path.read_text())
    names = _imports_and_calls(tree)
    assert not {"tqdm", "tqdm.auto"} & names, (
        "a progress bar of its own: use lidar_nav_envs.progress"
    )
    assert "matplotlib.pyplot" not in names and "matplotlib.use" not in names, (
        "pyplot or a backend switch: use lidar_nav_envs.plotting"
    )
    literals = {
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and type(node.value) is int
    }
    assert not SALTS & literals, "a seed salt written out: use the constant of lidar_nav_envs.seeds"
