"""The package as a user installs it: the wheel built from this tree, installed with its extras
into a fresh virtual environment outside the checkout, and every ``lidar-nav`` command and the
README's Python snippets run there, from a folder of their own, on tiny budgets.

Marked ``wheel`` (deselected by default: building and installing take minutes); ``.ci/run``
runs it after the test suite with ``python -m pytest -m wheel``. Set ``LIDAR_NAV_TORCH`` to the
torch requirement to install first (default ``torch==2.13.0``, the CPU wheel the project tests
with).
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from doc_snippets import python_blocks
from recordings_for_tests import flaser_log

pytestmark = pytest.mark.wheel

ROOT = Path(__file__).resolve().parents[1]
TORCH = os.environ.get("LIDAR_NAV_TORCH", "torch==2.13.0")


def run(args: list[str], cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run ``args`` in ``cwd`` with an environment that knows nothing of the checkout."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    done = subprocess.run(
        [str(a) for a in args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert done.returncode == 0, f"{args} failed ({done.returncode}):\n{done.stderr[-3000:]}"
    return done


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    run([sys.executable, "-m", "build", "--wheel", "--outdir", out, ROOT], cwd=out)
    (built,) = out.glob("lidar_nav_envs-*.whl")
    return built


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """``bin/`` of a fresh virtual environment holding the wheel with all its extras."""
    folder = tmp_path_factory.mktemp("venv")
    base = getattr(sys, "_base_executable", sys.executable)
    run([base, "-m", "venv", folder], cwd=folder)
    pip = [folder / "bin" / "python", "-m", "pip", "install", "--quiet"]
    run([*pip, TORCH], cwd=folder)
    run([*pip, f"{wheel}[all]"], cwd=folder)
    return folder / "bin"


@pytest.fixture(scope="module")
def user(tmp_path_factory) -> Path:
    """The user's own folder, where every command runs (nothing of the checkout in sight)."""
    return tmp_path_factory.mktemp("user")


def test_the_wheel_holds_every_module_and_data_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    places = {"lidar_nav_envs": "lidar_nav_envs", "wrappers": "lidar_nav_envs/wrappers"}
    places["pretrained"] = "lidar_nav_envs/pretrained"
    for folder, installed in places.items():
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in (".py", ".json", ".safetensors") and "__pycache__" not in path.parts:
                relative = path.relative_to(ROOT / folder).as_posix()
                assert f"{installed}/{relative}" in names, f"{folder}/{relative} not in the wheel"


def test_it_imports_from_the_venv_and_its_versions_agree(venv, user):
    code = (
        "import importlib.metadata as m, lidar_nav_envs as p; "
        "print(p.__file__); print(p.__version__, m.version('lidar-nav-envs'))"
    )
    where, versions = run([venv / "python", "-c", code], cwd=user).stdout.splitlines()
    assert Path(where).is_relative_to(venv.parent), where
    package, metadata = versions.split()
    assert package == metadata
    assert run([venv / "lidar-nav", "--version"], cwd=user).stdout.split() == ["lidar-nav", package]


TINY_TD3 = "--steps 200 --epoch-steps 100 --eval-episodes 2 --num-envs 2"
COMMANDS = [  # in order: later commands use what earlier ones made in the user's folder
    "models",
    "collect --rooms 4 --trajectories 2 --max-steps 6 --out data",
    "train-vae --model range --dataset data --run-dir vae --latent-dim 4 --max-images 16"
    " --batch-size 4 --snapshot-every 8 --threads 1",
    "export-vae --run-dir vae --name my-range-vae --out my-models",
    "pole-curve --run-dir vae --dataset data --out curve --max-scans 8",
    "bench-encoders --dataset data --encoders range-vae-simple-k16 --out bench --max-scans 8",
    "sweep-vae --dataset data --out sweep --model range --latent-dim 4 --max-images 8"
    " --batch-size 4 --bench-max-scans 8 --threads 1",
    f"train --obs latent --encoder range-vae-simple-k16 --run-dir agent {TINY_TD3}",
    f"train --obs oracle --engine sb3 --run-dir sb3 {TINY_TD3}",
    "evaluate --agent agent --episodes 2 --out evaluation.json",
    "evaluate --agent agent --env ClutteredRoom-v0 --episodes 2",
    "rollout --agent agent --episodes 1 --out agent.mp4",
    "export-policy --run-dir agent --out policy.onnx --check-scans 16",
    f"experiment --setups oracle-observation --seeds 1 --workers 1 --out experiment {TINY_TD3}",
    "experiment --setups oracle-observation --setup mine=my-models/my-range-vae --seeds 1"
    f" --workers 1 --out experiment-mine {TINY_TD3}",
    "import-scans --source log.clf --out real --block-scans 10",
    "rollout --episodes 1 --out rollout.gif",
]


@pytest.mark.parametrize("command", COMMANDS, ids=[c.split()[0] for c in COMMANDS])
def test_every_command_runs_from_the_installed_wheel(command, venv, user):
    argv = shlex.split(command)
    if argv[0] == "import-scans" and not (user / "log.clf").exists():
        ranges = np.full((40, 181), 4.0)
        poses = np.column_stack([np.linspace(0.0, 4.0, 40), np.zeros(40), np.zeros(40)])
        (user / "log.clf").write_text(flaser_log(ranges, poses))
    run([venv / "lidar-nav", *argv], cwd=user)


def test_bench_encoders_gives_the_packaged_boards_verdict(venv, user):
    """The encoder board travels in the wheel: bench-encoders predicts the agent from it."""
    if not (user / "bench" / "results.json").exists():
        run([venv / "lidar-nav", "collect", "--rooms", "4", "--trajectories", "2",
             "--max-steps", "6", "--out", "data"], cwd=user)  # fmt: skip
        run([venv / "lidar-nav", "bench-encoders", "--dataset", "data", "--encoders",
             "range-vae-simple-k16", "--out", "bench", "--max-scans", "8"], cwd=user)  # fmt: skip
    results = json.loads((user / "bench" / "results.json").read_text())
    assert results["board"]["note"] is None and results["board"]["members"] >= 16
    row = results["encoders"][0]
    assert "predicted_late_success" in row and "predicted_interval" in row
    run([venv / "lidar-nav", "bench-encoders", "--dataset", "data", "--encoders",
         "range-vae-simple-k16", "--out", "verdict", "--verdict-only"], cwd=user)  # fmt: skip
    alone = json.loads((user / "verdict" / "verdict.json").read_text())
    assert alone["metric"] == results["board"]["metric"]
    assert alone["encoders"][0]["verdict_cpu_seconds"] > 0
    assert "predicted_interval" in alone["encoders"][0]


def test_a_trained_agent_loads_and_acts_from_the_installed_wheel(venv, user):
    if not (user / "agent" / "config.json").exists():
        run([venv / "lidar-nav", "train", "--obs", "latent", "--encoder", "range-vae-simple-k16",
             "--run-dir", "agent", *TINY_TD3.split()], cwd=user)  # fmt: skip
    code = (
        "import lidar_nav_envs, numpy as np; policy = lidar_nav_envs.load_agent('agent'); "
        "env = policy.make_env(); obs, _ = env.reset(seed=0); action = policy(obs); "
        "assert env.action_space.contains(action), action; print(action)"
    )
    run([venv / "python", "-c", code], cwd=user)


def readme_snippets() -> list[str]:
    """README.md's python blocks, but those marked ``<!-- norun -->`` or ``<!-- slow -->``."""
    return python_blocks((ROOT / "README.md").read_text())


def test_the_readme_python_snippets_run(venv, user):
    """Every ``python`` block of README.md, in order, in one interpreter (later blocks use what
    earlier ones imported), with the files the snippets name made beforehand."""
    snippets = readme_snippets()
    assert snippets
    if "my_log.csv" in "".join(snippets):  # x, y, yaw and 360 ranges per row
        rows = np.column_stack([np.linspace(0, 3, 20), np.zeros((20, 2)), np.full((20, 360), 3.0)])
        np.savetxt(user / "my_log.csv", rows, delimiter=",")
    (user / "snippets.py").write_text("\n\n".join(snippets))
    run([venv / "python", "snippets.py"], cwd=user)
