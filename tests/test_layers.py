"""The package's layers point one way: no import cycle, imports inside functions counted, and
the low layers know nothing of the ones that call them (read from the source, not imported)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {
    "lidar_nav_envs": ROOT / "lidar_nav_envs",
    "lidar_nav_envs.wrappers": ROOT / "wrappers",
    "lidar_nav_envs.pretrained": ROOT / "pretrained",
}


def modules() -> dict[str, Path]:
    found = {}
    for prefix, folder in FOLDERS.items():
        for path in folder.rglob("*.py"):
            parts = [p for p in path.relative_to(folder).with_suffix("").parts if p != "__init__"]
            found[".".join([prefix, *parts])] = path
    return found


MODULES = modules()


def owner(name: str) -> str | None:
    """The package module that ``name`` (a module or a name in one) belongs to."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports(module: str) -> set[str]:
    """The package modules ``module`` imports anywhere in its body, functions included."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            targets = [base, *(f"{base}.{alias.name}" for alias in node.names)]
        else:
            continue
        for target in targets:
            resolved = owner(target)
            # `from pkg import sub` inside pkg's own modules reaches pkg/__init__ only by name
            if resolved and resolved != module and not module.startswith(f"{resolved}."):
                found.add(resolved)
    return found


GRAPH = {module: imports(module) for module in MODULES}


def reachable(start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for nxt in GRAPH[todo.pop()] - seen:
            seen.add(nxt)
            todo.append(nxt)
    return seen


def test_no_module_reaches_itself_through_its_imports():
    cycles = sorted(m for m in MODULES if m in reachable(m))
    assert not cycles, f"import cycle through {cycles}"


@pytest.mark.parametrize(
    ("low", "above"),
    [
        ("lidar_nav_envs.encoders", ("rl", "td3", "experiment", "cli", "wrappers", "sb3_adapters")),
        ("lidar_nav_envs.td3", ("rl", "experiment", "cli", "cluster")),
        ("lidar_nav_envs.wrappers", ("rl", "td3", "experiment", "cli", "sb3_adapters")),
        ("lidar_nav_envs.envs", ("wrappers", "models", "rl", "td3", "encoders", "cli")),
        ("lidar_nav_envs.geometry", ("envs", "sim", "wrappers", "models", "rl")),
    ],
)
def test_a_low_layer_knows_nothing_of_the_layers_above(low, above):
    inside = [m for m in MODULES if m == low or m.startswith(f"{low}.")]
    reached = set().union(*(reachable(m) for m in inside))
    banned = {f"lidar_nav_envs.{name}" for name in above}
    wrong = sorted(m for m in reached if any(m == b or m.startswith(f"{b}.") for b in banned))
    assert not wrong, f"{low} reaches {wrong}"


def test_nothing_imports_the_command_line():
    users = sorted(m for m, targets in GRAPH.items() if "lidar_nav_envs.cli" in targets)
    assert users == [], users
