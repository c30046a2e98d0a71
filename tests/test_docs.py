"""The documentation: the site builds with ``mkdocs build --strict`` (skipped where mkdocs is not
installed: ``pip install -e '.[docs]'``), its generated pages cover what they are generated
from, and the ``python`` blocks of README.md and docs/ run.

A block preceded by ``<!-- norun -->`` is not run; one preceded by ``<!-- slow -->`` runs only
with ``-m slow`` (docs/writing-docs.md). The blocks of one file run in order in one fresh
interpreter, in an empty folder, with the files they read made there first.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from doc_snippets import python_blocks

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(p for p in [ROOT / "README.md", *DOCS.rglob("*.md")] if "site" not in p.parts)


def _hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _files_for_snippets(folder: Path) -> None:
    rows = np.column_stack([np.linspace(0, 3, 20), np.zeros((20, 2)), np.full((20, 360), 3.0)])
    np.savetxt(folder / "my_log.csv", rows, delimiter=",")  # x, y, yaw and 360 ranges per row


def _run_blocks(page: Path, blocks: list[str], folder: Path) -> None:
    _files_for_snippets(folder)
    (folder / "blocks.py").write_text("\n\n".join(blocks))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(
        [sys.executable, "blocks.py"],
        cwd=folder,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    where = page.relative_to(ROOT)
    assert done.returncode == 0, f"the python blocks of {where} failed:\n{done.stderr[-3000:]}"


def _ids(pages: list[Path]) -> list[str]:
    return [p.relative_to(ROOT).as_posix() for p in pages]


FAST = [p for p in PAGES if python_blocks(p.read_text())]
SLOW = [p for p in PAGES if python_blocks(p.read_text(), kind="slow")]


@pytest.mark.parametrize("page", FAST, ids=_ids(FAST))
def test_the_python_blocks_run(page, tmp_path):
    _run_blocks(page, python_blocks(page.read_text()), tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("page", SLOW, ids=_ids(SLOW))
def test_the_slow_python_blocks_run(page, tmp_path):
    text = page.read_text()
    _run_blocks(page, python_blocks(text) + python_blocks(text, kind="slow"), tmp_path)


def test_the_block_markers_are_read():
    text = (
        "```python\nfast = 1\n```\n<!-- norun -->\n```python\nnever = 1\n```\n"
        "<!-- slow -->\n```python\nslow = 1\n```\n````markdown\n```python\ninside = 1\n```\n````\n"
    )
    assert python_blocks(text) == ["fast = 1\n"]
    assert python_blocks(text, kind="slow") == ["slow = 1\n"]


def test_the_readme_is_short_and_starts_with_the_quickstart():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines"
    assert lines[2:6] == [
        "```bash",
        "make demo   # set-up (.venv: torch 2.13 CPU, pybullet, SB3, ...) + the main job",
        ".venv/bin/python -m pytest   # the test suite (in the set-up of the first command)",
        "```",
    ]


def test_the_readme_links_point_at_files_that_exist():
    text = (ROOT / "README.md").read_text()
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if "://" not in target:
            assert (ROOT / target).exists(), f"README.md links to {target}, which is not there"


def test_the_docs_speak_of_the_project_alone():
    for page in PAGES:
        text = page.read_text()
        for word in ("/work/", "FACTS.md", "shared/data"):
            assert word not in text, f"{page.relative_to(ROOT)} mentions {word!r}"


def test_the_model_cards_cover_every_bundled_model():
    from lidar_nav_envs.pretrained import list_models, metadata

    cards = _hooks().bundled_models()
    for name in list_models():
        assert f"### `{name}`" in cards
        assert metadata(name)["weights"]["sha256"] in cards


def test_the_cli_reference_covers_every_command_and_flag():
    import argparse

    from lidar_nav_envs.cli import build_parser

    reference = _hooks().cli_reference()
    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    for name, command in sub.choices.items():
        assert f"## `lidar-nav {name}`" in reference
        for action in command._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help"):
                    assert f"`{flag}" in reference, f"{name} {flag} missing from the CLI reference"


def test_every_include_and_figure_the_pages_name_exists():
    hooks = _hooks()
    for page in DOCS.rglob("*.md"):
        text = page.read_text()
        for path in hooks.INCLUDE.findall(text):
            assert (ROOT / path[0]).is_file(), f"{page.name} includes {path[0]}, not there"
        for path in re.findall(r"\]\((/results/[^)]+)\)", text):
            assert (ROOT / path.lstrip("/")).is_file(), f"{page.name} shows {path}, not there"


def test_the_site_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    pytest.importorskip("material")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stderr[-4000:]}"
    site = tmp_path / "site"
    assert (site / "index.html").is_file()
    assert (site / "results" / "experiment_latent" / "curves.png").is_file()
    models = (site / "models" / "index.html").read_text()
    assert "range-vae-simple-k16-small-objects-x20" in models and "sha256" in models
    assert "lidar-nav train-vae" in (site / "cli" / "index.html").read_text()
    assert "Observation Space" in (site / "environments" / "index.html").read_text()
