"""The documentation: the site builds with ``mkdocs build --strict`` (skipped where mkdocs is not
installed: ``pip install -e '.[docs]'``), its generated pages cover what they are generated
from, and the ``python`` blocks of README.md and docs/ run.

A block preceded by ``<!-- norun -->`` is not run; one preceded by ``<!-- slow -->`` runs only
with ``-m slow`` (docs/writing-docs.md). The blocks of one file run in order in one fresh
interpreter, in an empty folder, with the files they read made there first.
"""

from __future__ import annotations

import importlib.util
import itertools
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from doc_snippets import python_blocks, shell_commands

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


def _python(args: list[str], folder: Path) -> subprocess.CompletedProcess:
    """This interpreter run on ``args`` in ``folder``, without the test run's PYTHONPATH."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(
        [sys.executable, *args], cwd=folder, env=env, capture_output=True, text=True, timeout=600
    )


def _run_blocks(page: Path, blocks: list[str], folder: Path) -> None:
    _files_for_snippets(folder)
    (folder / "blocks.py").write_text("\n\n".join(blocks))
    done = _python(["blocks.py"], folder)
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


# --- the shell commands of each page, walked in order ----------------------------------------

WRITES = {"--out", "--storage"}
"""Flags naming what a command writes (``--run-dir`` too for the training commands)."""
TRAINERS = {"train", "train-vae"}
REFERENCE_AGENTS = {"random", "pole-blind", "scripted-oracle"}
PATH_TYPES = {"existing_folder", "_agent_spec"}
"""The CLI's argument types that check a folder exists: the walk reads their flags as folders
the command reads and checks them against what the page wrote before."""
MADE_ELSEWHERE = re.compile(r"<!--\s*made elsewhere:\s*(?P<paths>[^>]*?)\s*-->")
"""``<!-- made elsewhere: PATH ... -->``: folders a page reads that another page or a script
makes (the page says which, in its prose)."""


def _walking_parser():
    """The CLI's parser with its folder checks left to the walk: ``(parser, reads)``, ``reads``
    the destinations of each command's folder-reading flags (those of :data:`PATH_TYPES`, and
    every ``--dataset`` and ``--rl-results``)."""
    import argparse

    from lidar_nav_envs.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    reads: dict[str, list[str]] = {}
    for name, command in sub.choices.items():
        for action in command._actions:
            if getattr(action.type, "__name__", "") in PATH_TYPES:
                action.type = None
                reads.setdefault(name, []).append(action.dest)
            elif action.dest in ("dataset", "rl_results"):
                reads.setdefault(name, []).append(action.dest)
    return parser, reads


def _lidar_nav(command: list[str]) -> list[str] | None:
    """The argv after ``lidar-nav`` (run as ``lidar-nav`` or ``.venv/bin/lidar-nav``)."""
    return command[1:] if Path(command[0]).name == "lidar-nav" else None


def _example(command: list[str]) -> list[str] | None:
    """``[script, *argv]`` of ``python examples/X.py ...`` (any python), else None."""
    if Path(command[0]).name.startswith("python") and len(command) > 1:
        if command[1].startswith("examples/"):
            return command[1:]
    return None


def _values(argv: list[str], flags: set[str]) -> list[str]:
    found = []
    for i, word in enumerate(argv):
        name, _, inline = word.partition("=")
        if name in flags:
            value = inline or (argv[i + 1] if i + 1 < len(argv) else "")
            found.extend(v for v in value.split(",") if v)
    return found


def _covered(path: str, written: list[str], committed: Path) -> bool:
    """``path`` is a folder (or inside one, or holds one) that an earlier command wrote, or is
    committed in the repository."""
    parts = Path(path).parts
    for made in written:
        other = Path(made).parts
        if parts[: len(other)] == other or other[: len(parts)] == parts:
            return True
    return (committed / path).exists()


@pytest.fixture(scope="module")
def example_help():
    helps: dict[str, str] = {}

    def get(script: str) -> str:
        if script not in helps:
            done = _python([script, "--help"], ROOT)
            assert done.returncode == 0, f"{script} --help failed:\n{done.stderr[-2000:]}"
            helps[script] = done.stdout
        return helps[script]

    return get


def walk_shell_commands(text: str, example_help, committed: Path = ROOT) -> list[str]:
    """What is wrong with the shell commands of a page's bash blocks, walked in order: every
    ``lidar-nav`` command parses with the real parser, every ``python examples/X.py`` exists
    and takes the flags given, and every folder a command reads was written by an earlier
    command of the page, is in ``committed`` (the repository) or is named as made elsewhere."""
    import contextlib
    import io

    parser, folder_flags = _walking_parser()
    problems = []
    written = [p for match in MADE_ELSEWHERE.finditer(text) for p in match["paths"].split()]
    for command in shell_commands(text):
        shown = " ".join(command)
        argv, example = _lidar_nav(command), _example(command)
        if argv is not None:
            if "--help" in argv or "-h" in argv:
                continue
            errors = io.StringIO()
            try:
                with contextlib.redirect_stderr(errors):
                    args = parser.parse_args(argv)
            except SystemExit:
                last = errors.getvalue().strip().splitlines()[-1:]
                problems.append(f"`{shown}` does not parse: {last}")
                continue
            reads = []
            for dest in folder_flags.get(argv[0], []):
                value = getattr(args, dest, None)
                values = value if isinstance(value, list) else [value]
                reads += [
                    f"data/{v}" if dest == "dataset" and v in ("simple", "cluttered") else v
                    for v in values
                    if v is not None and v not in REFERENCE_AGENTS
                ]
            problems += [
                f"`{shown}` reads {path}, which no earlier command on the page writes "
                "(or mark it <!-- made elsewhere: PATH --> and say where it is made)"
                for path in reads
                if not _covered(path, written, committed)
            ]
            written += _values(argv, WRITES)
            if argv[0] in TRAINERS:
                written += _values(argv, {"--run-dir"})
        elif example is not None:
            script, *flags = example
            if not (ROOT / script).is_file():
                problems.append(f"`{shown}`: there is no {script}")
                continue
            if script.endswith(".py"):
                usage = example_help(script)
                problems += [
                    f"`{shown}`: {script} takes no {flag.partition('=')[0]}"
                    for flag in flags
                    if flag.startswith("--") and flag.partition("=")[0] not in usage
                ]
            written += _values(flags, WRITES)
    return problems


SHELL_PAGES = [p for p in PAGES if shell_commands(p.read_text())]


@pytest.mark.parametrize("page", SHELL_PAGES, ids=_ids(SHELL_PAGES))
def test_the_shell_commands_of_a_page_run_in_order(page, example_help):
    where = page.relative_to(ROOT).as_posix()
    problems = walk_shell_commands(page.read_text(), example_help)
    assert not problems, f"{where}:\n" + "\n".join(problems)


def test_the_shell_walk_catches_a_bad_flag_and_an_unmade_folder(tmp_path, example_help):
    unmade = "lidar-nav bench-encoders --dataset data/never-made --encoders x --out o"
    for bad in (
        "lidar-nav train --no-such-flag 1",
        unmade,
        "python examples/train_td3.py --no-such-flag 3",
        "python examples/no_such_example.py",
    ):
        assert walk_shell_commands(f"```bash\n{bad}\n```\n", example_help, tmp_path), bad
    made = f"<!-- made elsewhere: data/never-made -->\n```bash\n{unmade}\n```\n"
    assert walk_shell_commands(made, example_help, tmp_path) == []
    walked = "```bash\nlidar-nav collect --out data/x\n" + unmade.replace("never-made", "x")
    assert walk_shell_commands(walked + "\n```\n", example_help, tmp_path) == []


# --- what the examples write, the extras, the figures in prose --------------------------------


def test_the_examples_never_write_into_the_committed_results():
    """An example's default ``--out`` and the commands its docstring shows write under runs/ or
    outputs/ (ignored by git), never into results/, which holds the committed results."""
    for script in sorted((ROOT / "examples").iterdir()):
        if script.name == "encoder_board.py":  # its own owner's: it writes the board's results
            continue
        text = script.read_text()
        for found in re.findall(r"(?:--out|DATA=\$\{DATA:-|RUNS=\$\{RUNS:-)[ =]?\"?(\S+)", text):
            assert not found.startswith("results/"), f"examples/{script.name} writes {found}"
        for found in re.findall(r'"--out",\s*(?:\w+=[^,]+,\s*)*default="([^"]+)"', text):
            assert not found.startswith("results/"), f"examples/{script.name} writes {found}"


def _extras() -> dict[str, list[str]]:
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return project["optional-dependencies"]


def test_the_install_page_lists_every_extra_and_what_it_brings():
    """install.md's table of extras has a row for every extra of pyproject.toml, naming each of
    its distributions (the README links to it rather than repeating it)."""
    rows = {}
    for line in (DOCS / "install.md").read_text().splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0].startswith("`"):
            for name in re.findall(r"`([\w-]+)`", cells[0]):
                rows[name] = cells[1].replace("\\", "").lower()
    for extra, requirements in _extras().items():
        assert extra in rows, f"docs/install.md has no row for the extra {extra!r}"
        if extra == "all":
            continue
        for requirement in requirements:
            name = re.split(r"[<>=\[ ;]", requirement)[0].lower()
            assert name in rows[extra], f"docs/install.md: the {extra!r} row leaves out {name}"
    readme = (ROOT / "README.md").read_text()
    assert "docs/install.md" in readme and "| `sb3` |" not in readme


def test_the_quick_start_stands_in_one_place():
    """The README's first block is the quick start; the docs show it generated from there, and
    no page types both of its commands again."""
    quickstart = shell_commands(_hooks().quickstart())
    assert quickstart == [["make", "demo"], [".venv/bin/python", "-m", "pytest"]]
    for page in DOCS.rglob("*.md"):
        commands = shell_commands(page.read_text())
        repeated = all(command in commands for command in quickstart)
        assert not repeated, f"{page.relative_to(ROOT)} repeats the quick start"


def test_the_reference_agents_table_is_the_evaluate_records():
    """training.md's table of the reference agents is generated from the records of
    ``lidar-nav evaluate --out`` in results/reference_agents/, with their seed and command."""
    import json

    table = _hooks().reference_agents()
    assert "<!-- generated: reference-agents -->" in (DOCS / "training.md").read_text()
    for path in sorted((ROOT / "results" / "reference_agents").glob("*.json")):
        record = json.loads(path.read_text())
        assert f"--seed {record['seed']}" in record["command"]
        assert record["command"] in table
        assert f"seed {record['seed']:,}" in table
        for row in record["references"].values():
            low, high = row["success_interval"]
            assert f"{row['success_rate']:.2f} [{low:.2f}, {high:.2f}]" in table


def _summary(folder: str) -> dict:
    import json

    return json.loads((ROOT / "results" / folder / "summary.json").read_text())["summary"]


def _mean(values) -> float:
    return float(np.mean(values))


def _steps(folder: str, setup: str) -> int:
    return _summary(folder)[setup]["against_learned_control"]["steps"][-1]


def _solved_steps(folder: str, setup: str) -> str:
    epochs = _summary(folder)[setup]["epochs_until_solved"]
    return f"{min(epochs) * 2000:,}-{max(epochs) * 2000:,}"


def _figures() -> list[tuple[str, str]]:
    """``(page, text)``: figures in prose, written from the results files they come from; each
    text must stand in its page as written (line breaks aside)."""
    latent, ten = "experiment_latent", "experiment_latent_10seeds"
    s, t = _summary(latent), _summary(ten)
    image_control = _mean(s["image-vae"]["against_learned_control"]["control_late_success"])
    range_control = _mean(s["range-vae"]["against_learned_control"]["control_late_success"])
    assert round(image_control, 2) == round(range_control, 2)  # "at the same steps": one figure
    readme = (
        f"late success {s['range-vae']['late_success_mean']:.2f} after "
        f"{_steps(latent, 'range-vae'):,} env steps, {s['image-vae']['late_success_mean']:.2f} "
        f"and {s['image-beta-vae']['late_success_mean']:.2f} after "
        f"{_steps(latent, 'image-vae'):,}, against the control's {image_control:.2f} at the same "
        f"steps, {s['range-vae']['seeds']} seeds each"
    )
    pole = t["range-vae-small-objects"]
    carried = (
        f"late success {pole['late_success_mean']:.2f} after "
        f"{_steps(ten, 'range-vae-small-objects'):,} steps, {pole['seeds_solved']} of "
        f"{pole['seeds']} seeds solved"
    )
    pace = (
        f"solved after {_solved_steps(ten, 'image-vae-small-objects')} steps on each of "
        f"{t['image-vae-small-objects']['seeds']} seeds, against "
        f"{_solved_steps(ten, 'range-vae-small-objects')}"
    )
    assert t["image-vae-small-objects"]["seeds_solved"] == t["image-vae-small-objects"]["seeds"]
    return [("README.md", readme), ("README.md", carried), ("README.md", pace)]


def test_the_figures_in_prose_are_those_of_the_results():
    for page, text in _figures():
        prose = " ".join((ROOT / page).read_text().split())
        assert text in prose, f"{page} does not say, as the results do: {text!r}"


# --- the figures of the results pages, each read from its results file -----------------------


def _csv(path: str) -> list[dict[str, str]]:
    import csv

    with (ROOT / path).open() as handle:
        return list(csv.DictReader(handle))


def _main_job_row(folder: str, *, bold: bool = False) -> str:
    """``final | best (epoch) | mean of the last 10`` of a run's evaluations.csv, as the table
    of main-job.md shows them (``bold``: the final success in bold)."""
    rows = _csv(f"results/{folder}/evaluations.csv")
    success = [float(r["success_rate"]) for r in rows]
    best = max(success)
    epoch = int(rows[success.index(best)]["epoch"])
    final = f"**{success[-1]:.2f}**" if bold else f"{success[-1]:.2f}"
    return f"| {final} | {best:.2f} ({epoch}) | {_mean(success[-10:]):.2f} |"


def _late(folder: str, setup: str) -> str:
    s = _summary(folder)[setup]
    return f"{s['late_success_mean']:.2f} (" + ", ".join(f"{x:.2f}" for x in s["late_success"])


def _against(folder: str, setup: str) -> dict:
    return _summary(folder)[setup]["against_learned_control"]


def _p(value: float) -> str:
    """A p-value as the pages round it: two decimals, three below 0.01."""
    if value < 0.001:
        return "p < 0.001"
    return f"p = {value:.3f}" if value < 0.01 else f"p = {value:.2f}"


def _epochs(folder: str, setup: str) -> list[int]:
    return _summary(folder)[setup]["epochs_until_solved"]


def _gain(model: str) -> str:
    from lidar_nav_envs.pretrained import metadata

    return f"{metadata(model)['pole_metrics']['information']['mlp']['gain']:+.2f}"


def _span(values) -> str:
    return f"{min(values)}-{max(values)}"


def _sd(values) -> str:
    return f"{np.std(values, ddof=1):.2f}"


def _results_figures() -> list[tuple[str, str]]:
    """``(page, text)``: figures of the results pages (docs/results/, models.md), each written
    here from the results file it comes from (summary.json, evaluations.csv, a sidecar)."""
    latent, ten, goal = "experiment_latent", "experiment_latent_10seeds", "experiment"
    s, t, g = _summary(latent), _summary(ten), _summary(goal)
    late = {name: f"{row['late_success_mean']:.2f}" for name, row in s.items()}
    late10 = {name: f"{row['late_success_mean']:.2f}" for name, row in t.items()}
    pole, image = _against(latent, "range-vae-small-objects"), "image-vae-small-objects"
    control = f"{_mean(pole['control_late_success']):.2f}"
    x1000, paper = _against(latent, "range-vae-x1000"), _against(latent, "range-vae")
    plain, beta = _against(latent, "image-vae"), _against(latent, "image-beta-vae")
    scratch = _against(latent, "no-pretraining")
    image10, range10 = _against(ten, image), _against(ten, "range-vae-small-objects")
    refs = json_file("results/main_job/references.json")
    walker = json_file("results/experiment/summary.json")["references"]["pole-blind"]
    experiment, main_job = "docs/results/experiment.md", "docs/results/main-job.md"
    first = _epochs(latent, "range-vae-small-objects")
    return [
        (experiment, f"reaches 0.9 first at epochs {first[0]}, {first[1]} and {first[2]}"),
        (experiment, f"late success {_late(latent, 'range-vae-small-objects')} per seed)"),
        (
            experiment,
            f"{pole['difference']:.2f} above the learned control at the same steps "
            f"({control}; Welch {_p(pole['welch_p'])}",
        ),
        (experiment, f"late success of {_late(latent, image)})"),
        (experiment, f"{_against(latent, image)['difference']:.2f} above its own"),
        (
            experiment,
            f"late success {late['range-vae-x1000']} after 120,000 steps, "
            f"{x1000['difference']:+.2f} over its own control "
            f"({_mean(x1000['control_late_success']):.2f}; {_p(x1000['welch_p'])})",
        ),
        (
            experiment,
            f"{late['range-vae']} at 120,000 steps, the control's level "
            f"({paper['difference']:+.2f}, {_p(paper['welch_p'])})",
        ),
        (
            experiment,
            f"late success {late['image-vae']} and {late['image-beta-vae']} after 60,000 steps, "
            f"where the control stood at {_mean(plain['control_late_success']):.2f} "
            f"({plain['difference']:+.2f}, {_p(plain['welch_p'])}; "
            f"{beta['difference']:+.2f}, {_p(beta['welch_p'])}",
        ),
        (experiment, f"late success {late['oracle-observation']}): the ceiling"),
        (
            experiment,
            f"late success {late['no-pretraining']} at 12,000-20,000 steps, "
            f"{scratch['difference']:.2f} above the learned control "
            f"({_mean(scratch['control_late_success']):.2f}, {_p(scratch['welch_p'])})",
        ),
        (
            experiment,
            f"its late success is {late10[image]} (sd {_sd(t[image]['late_success'])}) against "
            f"the range latent's {late10['range-vae-small-objects']} "
            f"(sd {_sd(t['range-vae-small-objects']['late_success'])}",
        ),
        (
            experiment,
            f"and {image10['difference']:.2f} above its own control "
            f"({late10[image + '-pole-blind']}",
        ),
        (
            experiment,
            f"{range10['difference']:+.2f} above its control's {late10['learned-pole-blind']}",
        ),
        (
            experiment,
            f"({g['range-vae']['seeds_solved']}/{g['range-vae']['seeds']} seeds within "
            f"{_span(_epochs(goal, 'range-vae'))} epochs)",
        ),
        (
            experiment,
            f"final success {min(g['image-vae']['final_success']):.2f}-"
            f"{max(g['image-vae']['final_success']):.2f}, above the pole-blind walker's "
            f"{walker['success_rate']:.2f}",
        ),
        (
            experiment,
            f"({g['image-beta-vae']['seeds_solved']}/3 seeds in "
            f"{_span(_epochs(goal, 'image-beta-vae'))} epochs, with "
            f"{_span(g['image-beta-vae']['forgetting_drops'])} forgetting drops)",
        ),
        (
            experiment,
            f"solves the task in {_span(_epochs(goal, 'oracle-observation'))} epochs: the ceiling",
        ),
        (main_job, "batched engine " + _main_job_row("main_job", bold=True)),
        (main_job, "ratio 1) " + _main_job_row("main_job_sb3")),
        (main_job, "stable-baselines3 " + _main_job_row("main_job_sb3_control")),
        (
            main_job,
            "| pole-blind walker (scripted; reaches the pole by chance) | "
            f"{refs['pole-blind']['success_rate']:.2f} |",
        ),
        (main_job, f"| random actions | {refs['random']['success_rate']:.2f} |"),
        (
            main_job,
            "| scripted oracle (privileged geometry) | "
            f"{refs['scripted-oracle']['success_rate']:.2f} |",
        ),
        (
            main_job,
            f"120,000 (late success {late['range-vae-small-objects']}, {pole['difference']:.2f} "
            f"above the learned control, {_p(pole['welch_p'])})",
        ),
        (
            "docs/models.md",
            f"carries the pole (MLP gain {_gain('image-vae-simple-k16-small-objects-x1000')})",
        ),
        (
            "docs/models.md",
            f"at the same loss (gain {_gain('range-vae-simple-k16-small-objects-x1000')})",
        ),
    ]


def json_file(path: str) -> dict:
    import json

    return json.loads((ROOT / path).read_text())


# --- the encoder benchmark and the pole pages, each figure from its results file -------------


def _plain(text: str) -> str:
    """``text`` as the figure tests read it: line breaks and bold marks aside."""
    return " ".join(text.replace("**", "").split())


def _bench(folder: str) -> dict[str, dict]:
    """``{encoder: its row}`` of ``results/encoders/<folder>/results.json`` (bench-encoders)."""
    return {
        row["name"]: row for row in json_file(f"results/encoders/{folder}/results.json")["encoders"]
    }


def _sidecar(model: str) -> dict:
    from lidar_nav_envs.pretrained import metadata

    return metadata(model)


def _benchmark_row(dataset: str, name: str) -> str:
    """A row of table-1.md's table up to its paper column, from ``results/encoders/<dataset>``."""
    row = _bench(dataset)[name]
    pole = row["probe_target"]["r2"]
    rl = row["rl"]
    cells = [
        dataset,
        f"`{name}`",
        f"{row['fp']['mean']:.1f}",
        f"{row['fn']['mean']:.1f}",
        f"{row['mse']['mean']:.1f}",
        "–" if pole is None else f"{pole:.3f}",
        f"{row['probe_obstacle']['r2']:.3f}",
        "–" if rl is None else f"{rl['success']:.2f}",
    ]
    return "| " + " | ".join(cells) + " |"


TABLE_ONE = {
    "simple": ("image-vae-simple-k16", "range-vae-simple-k16", "image-vae-simple-k16-beta3"),
    "cluttered": ("image-vae-cluttered-k32", "range-vae-cluttered-k32"),
    "real": ("image-vae-real-k16", "range-vae-real-k16", "image-vae-simple-k16"),
}
"""The rows of table-1.md: each dataset's encoders, in the order of its table."""


def _table_one_figures() -> list[tuple[str, str]]:
    """``(page, text)``: the figures of docs/results/table-1.md, from the benchmark's
    results.json of each dataset and the bundled models' sidecars."""
    import math

    page = "docs/results/table-1.md"
    found = [
        (page, _benchmark_row(dataset, name))
        for dataset, names in TABLE_ONE.items()
        for name in names
    ]
    image = {"simple": "image-vae-simple-k16", "cluttered": "image-vae-cluttered-k32"}
    image["real"] = "image-vae-real-k16"
    ranges = {d: n.replace("image-", "range-") for d, n in image.items()}
    mse = {
        d: (_bench(d)[image[d]]["mse"]["mean"], _bench(d)[ranges[d]]["mse"]["mean"]) for d in image
    }
    fn = {d: (_bench(d)[image[d]]["fn"]["mean"], _bench(d)[ranges[d]]["fn"]["mean"]) for d in image}
    worst = max(
        w["p"]
        for d in image
        for w in json_file(f"results/encoders/{d}/results.json")["welch"]
        if w["metric"] == "mse" and {w["a"], w["b"]} == {image[d], ranges[d]}
    )
    bound = math.floor(-math.log10(worst) / 10) * 10 if worst > 0 else 300
    change = {d: 100 * (a - b) / b for d, (a, b) in fn.items()}
    found.append(
        (
            page,
            f"(simple {mse['simple'][0]:.0f} vs {mse['simple'][1]:.0f}, cluttered "
            f"{mse['cluttered'][0]:.0f} vs {mse['cluttered'][1]:.0f}, real {mse['real'][0]:.0f} "
            f"vs {mse['real'][1]:.0f}; Welch p < 1e-{bound})",
        )
    )
    found.append(
        (
            page,
            f"(image {-change['simple']:.0f} % lower on simple, {change['cluttered']:.0f} % and "
            f"{change['real']:.0f} % higher on cluttered and real;",
        )
    )
    found.append(
        (page, f"(image MSE {mse['simple'][0]:.0f} vs 240 and {mse['cluttered'][0]:.0f} vs 299)")
    )
    simple, cluttered = _sidecar(image["simple"]), _sidecar(image["cluttered"])
    found.append(
        (
            page,
            f"{simple['training']['images_seen']:,} images for the simple one, "
            f"{cluttered['training']['images_seen']:,} (less than half an epoch)",
        )
    )
    assert cluttered["training"]["images_seen"] < cluttered["dataset"]["num_scans"] / 2
    range_fp = [_bench(d)[ranges[d]]["fp"]["mean"] for d in ("simple", "cluttered")]
    assert round(min(range_fp), -1) == round(max(range_fp), -1)  # "about" one figure
    found.append((page, f"(FP about {round(range_fp[0], -1):.0f} vs 270-290)"))
    elbo = cluttered["losses"]["final_validation"]
    found.append((page, f"the sidecar keeps the final validation -ELBO, {elbo:,.0f})"))
    found.append(
        (page, f"(image MSE {mse['real'][0]:.0f} vs 164, raw {mse['real'][1]:.0f} vs 533)")
    )
    transfer = _bench("real")["image-vae-simple-k16"]["mse"]["mean"]
    found.append(
        (
            page,
            f"real scans has MSE {transfer:.0f} (paper: 244.86), worse than the in-domain image "
            f"VAE ({mse['real'][0]:.0f}) and better than the in-domain raw-range VAE "
            f"({mse['real'][1]:.0f})",
        )
    )
    s = _bench("simple")
    rl = [s[name]["rl"]["success"] for name in TABLE_ONE["simple"]]
    pole = [s[name]["probe_target"]["r2"] for name in TABLE_ONE["simple"]]
    rmse = [s[name]["probe_target"]["rmse_m"] for name in TABLE_ONE["simple"]]
    found.append(
        (page, f"worst agent ({rl[0]:.2f} late success against {rl[1]:.2f} and {rl[2]:.2f})")
    )
    assert sorted(pole) == pole and sorted(rl) == rl  # "ranks the three encoders as RL does"
    found.append((page, f"(R^2 {pole[0]:.2f} < {pole[1]:.2f} < {pole[2]:.2f})"))
    found.append((page, f"(R^2 <= {max(pole):.2f}, RMSE {min(rmse):.1f}-{max(rmse):.1f} m)"))
    for dataset in ("simple", "cluttered"):
        data = _sidecar(image[dataset])["dataset"]
        found.append(
            (
                page,
                f"`{dataset}` {data['rooms']} rooms x {data['trajectories_per_room']} trajectories "
                f"({data['num_scans']:,} scans, test {data['split_rooms']['test']} rooms",
            )
        )
    real = _sidecar(image["real"])["dataset"]
    test_scans = json_file("results/encoders/real/results.json")["dataset"]["scans"]["test"]
    found.append(
        (
            page,
            f"`real` Killian Court ({real['num_scans']:,} scans, test "
            f"{real['split_rooms']['test']} blocks = {test_scans} scans)",
        )
    )
    return found


def _pole_cells(folder: str, name: str) -> str:
    """The pole-metric cells of an encoder in pole.md's table, from ``results/encoders/<folder>``:
    p(occupied) pole / wall, near the pole (chance), range errors (range VAEs), MLP R²
    baseline / latent / both, and the gains of the three probes."""
    row = _bench(folder)[name]
    recon, info = row["pole_reconstruction"], row["pole_information"]
    mlp = info["mlp"]
    cells = [
        f"{recon['pole_probability']:.3f} / {recon['wall_probability']:.3f}",
        f"{recon['near_pole_fraction']:.2f} ({recon['near_pole_chance']:.2f})",
        "–"
        if recon.get("pole_range_error") is None
        else f"{recon['pole_range_error']:.2f} / {recon['other_range_error']:.2f} m",
        " / ".join(f"{mlp[part]['r2']:.2f}" for part in ("baseline", "latent", "combined")),
        ", ".join(f"{info[probe]['gain']:+.2f}" for probe in ("mlp", "ridge", "knn")),
    ]
    return "| " + " | ".join(cells) + " |"


POLE_TABLE = {
    "range-vae-simple-k16": "simple-pole",
    "range-vae-simple-k16-small-objects-x20": "simple-pole",
    "image-vae-simple-k16": "simple-pole-image",
    "image-vae-simple-k16-beta3": "simple-pole-image",
    "image-vae-simple-k16-small-objects-x1000": "simple-pole-image-x1000",
    "range-vae-simple-k16-small-objects-x1000": "simple-pole-range-x1000",
}
"""The rows of pole.md's table: each encoder and the benchmark folder it was measured in."""


def _curve(folder: str) -> list[dict[str, float]]:
    """``results/<folder>/pole_curve.csv`` (``lidar-nav pole-curve``), its numbers as floats."""
    return [
        {k: float(v) for k, v in row.items() if k != "run"}
        for row in _csv(f"results/{folder}/pole_curve.csv")
    ]


def _at(folder: str, images: int) -> dict[str, float]:
    (row,) = [r for r in _curve(folder) if int(r["images_seen"]) == images]
    return row


def _gains(block: dict) -> str:
    """``+M (ridge +R, k-NN +K)`` of a pole-curve row or a benchmark row's pole information."""
    if "mlp_gain" in block:
        mlp, ridge, knn = block["mlp_gain"], block["ridge_gain"], block["knn_gain"]
    else:
        mlp, ridge, knn = (block[p]["gain"] for p in ("mlp", "ridge", "knn"))
    return f"{mlp:+.2f} (ridge {ridge:+.2f}, k-NN {knn:+.2f})"


def _drawn(recon: dict) -> str:
    """How a decoder draws the pole, as pole.md's cluttered paragraph says it."""
    return (
        f"p(occupied) {recon['pole_probability']:.3f} at pole pixels against "
        f"{recon['wall_probability']:.3f} at walls, samples near the pole "
        f"{recon['near_pole_fraction']:.2f}"
    )


def _pole_figures() -> list[tuple[str, str]]:
    """``(page, text)``: the figures of docs/results/pole.md, from the benchmark's results.json
    of its folders, the pole curves' CSVs and the bundled models' sidecars."""
    page = "docs/results/pole.md"
    found = [(page, f"`{name}` ") for name in POLE_TABLE]
    found += [(page, _pole_cells(folder, name)) for name, folder in POLE_TABLE.items()]
    paper = _bench("cluttered-pole")["range-vae-cluttered-k32"]
    recon = paper["pole_reconstruction"]
    found.append(
        (
            page,
            f"{_drawn(recon)} against a chance of {recon['near_pole_chance']:.2f} (obstacles "
            "everywhere), range error "
            f"{recon['pole_range_error']:.2f} m on the pole's beams against "
            f"{recon['other_range_error']:.2f} m on the others, MLP gain "
            + _gains(paper["pole_information"]),
        )
    )
    image = _bench("cluttered-pole-image")["image-vae-cluttered-k32"]
    recon_i = image["pole_reconstruction"]
    found.append(
        (
            page,
            f"{_drawn(recon_i)} (chance {recon_i['near_pole_chance']:.2f}), "
            "MLP gain " + _gains(image["pole_information"]),
        )
    )
    weighted = _bench("cluttered-pole-small-objects")["range-vae-cluttered-k32-small-objects-x20"]
    recon_w = weighted["pole_reconstruction"]
    found.append(
        (
            page,
            f"error {recon_w['pole_range_error']:.2f} m on the target pole's beams against "
            f"{recon_w['other_range_error']:.2f} m on the others (the paper-ELBO model: "
            f"{recon['pole_range_error']:.2f} / {recon['other_range_error']:.2f} m), "
            f"p(occupied) {recon_w['pole_probability']:.3f} at the pole's pixels against "
            f"{recon_w['wall_probability']:.3f} at walls",
        )
    )
    found.append(
        (
            page,
            "(test split: "
            + ", ".join(
                f"{metric.upper()} {weighted[metric]['mean']:.0f} against "
                f"{paper[metric]['mean']:.0f}"
                for metric in ("fp", "fn", "mse")
            )
            + " pixels per scan; nearest-obstacle probe R^2 "
            f"{weighted['probe_obstacle']['r2']:.2f} against {paper['probe_obstacle']['r2']:.2f})",
        )
    )
    cluttered = _curve("pole_curve_cluttered")
    gains = [r["mlp_gain"] for r in cluttered]
    found.append(
        (
            page,
            f"(MLP gain {min(gains):+.2f} to {max(gains):+.2f} at every snapshot from "
            f"{int(cluttered[0]['images_seen']):,} to {int(cluttered[-1]['images_seen']):,} scans)",
        )
    )
    paper_range = _bench("simple-pole")["range-vae-simple-k16"]
    recon_p = paper_range["pole_reconstruction"]
    probes = [paper_range["pole_information"][p]["gain"] for p in ("mlp", "ridge", "knn")]
    found += [
        (
            page,
            f"(range error {recon_p['pole_range_error']:.2f} m on the pole's beams, "
            f"{recon_p['other_range_error']:.2f} m on the others)",
        ),
        (
            page,
            f"({recon_p['near_pole_fraction']:.2f} against {recon_p['near_pole_chance']:.2f})",
        ),
        (page, f"(gain {min(probes):+.2f} to {max(probes):+.2f})"),
    ]
    x20 = _bench("simple-pole")["range-vae-simple-k16-small-objects-x20"]
    recon_x = x20["pole_reconstruction"]
    x20_images = _sidecar("range-vae-simple-k16-small-objects-x20")["training"]["images_seen"]
    mlp = x20["pole_information"]["mlp"]
    found += [
        (
            page,
            f"After {x20_images:,} scans the decoder draws the pole: its samples come within "
            "0.3 m of it in "
            f"{100 * recon_x['near_pole_fraction']:.0f} % of the scans (chance "
            f"{100 * recon_x['near_pole_chance']:.0f} %), range error on the pole's beams "
            f"{recon_x['pole_range_error']:.2f} m",
        ),
        (
            page,
            f"with R^2 {mlp['latent']['r2']:.2f} from the latent alone and "
            f"{mlp['combined']['r2']:.2f} with the room features, against "
            f"{mlp['baseline']['r2']:.2f} for the room alone (gain {mlp['gain']:+.2f})",
        ),
        (
            page,
            f"({x20['pole_information']['ridge']['gain']:+.2f}, "
            f"{x20['pole_information']['knn']['gain']:+.2f}): the latent holds the pole",
        ),
        (
            page,
            f"after {_sidecar('range-vae-simple-k16')['training']['images_seen']:,} scans, "
            f"stands at gain {paper_range['pole_information']['mlp']['gain']:+.2f}",
        ),
    ]
    x1000, first, second, third = "pole_curve_image_x1000", 8000, 16000, 24000
    a, b, c = _at(x1000, first), _at(x1000, second), _at(x1000, third)
    bench = _bench("simple-pole-image-x1000")["image-vae-simple-k16-small-objects-x1000"]
    info = bench["pole_information"]
    found += [
        (
            page,
            f"after 8,000 images: MLP gain {_gains(a)}, the pole's pixels drawn at "
            f"{a['pole_probability']:.2f} against {a['wall_probability']:.2f} at walls; after "
            f"16,000 images {b['mlp_gain']:+.2f} and {b['pole_probability']:.2f} against "
            f"{b['wall_probability']:.2f}",
        ),
        (
            page,
            f"gain {info['mlp']['gain']:+.2f}, ridge {info['ridge']['gain']:+.2f}, k-NN "
            f"{info['knn']['gain']:+.2f}, the pole's position read from the latent with R^2 "
            f"{info['mlp']['latent']['r2']:.2f} by the MLP and {bench['probe_target']['r2']:.2f}"
            " by the benchmark's linear probe",
        ),
        (
            page,
            f"The walls' probability fell from {a['wall_probability']:.2f} to "
            f"{b['wall_probability']:.2f} between 8,000 and 16,000 images "
            f"({c['wall_probability']:.2f} after 24,000, the pole's {c['pole_probability']:.2f})",
        ),
    ]
    plain = _bench("simple")["image-vae-simple-k16"]
    x20_fresh = _bench("simple-pole-range-x1000")["range-vae-simple-k16-small-objects-x20"]

    def errors(row: dict, sep: str) -> str:
        return sep.join(f"{row[m]['mean']:,.0f}" for m in ("fp", "fn", "mse"))

    found.append(
        (
            page,
            f"FP {bench['fp']['mean']:,.0f}, FN {bench['fn']['mean']:,.0f}, MSE "
            f"{bench['mse']['mean']:,.0f} pixels per scan, against {errors(plain, ' / ')} for "
            f"`image-vae-simple-k16` and {errors(x20_fresh, ' / ')} for the x20 range VAE",
        )
    )
    elbo = _sidecar("image-vae-simple-k16-small-objects-x1000")["losses"]["final_validation"]
    plain_elbo = _sidecar("image-vae-simple-k16")["losses"]["final_validation"]
    found.append((page, f"is {elbo:,.0f} nats per scan against {plain_elbo:,.0f}"))
    down20 = _at("pole_curve_image_x20_from_x1000", 8000)
    found.append(
        (
            page,
            f"(MLP gain {down20['mlp_gain']:+.2f}, the pole's pixels at "
            f"{down20['pole_probability']:.2f} and the walls' at {down20['wall_probability']:.2f})",
        )
    )
    down100 = _curve("pole_curve_image_x100_from_x1000")
    pole100 = [r["pole_probability"] for r in down100]
    wall100 = [r["wall_probability"] for r in down100]
    found.append(
        (
            page,
            "(" + ", ".join(f"{r['mlp_gain']:+.2f}" for r in down100) + " after 8,000, 16,000 "
            f"and 24,000 images, the pole's pixels at {min(pole100):.2f}-{max(pole100):.2f}) but "
            f"the walls do not come back ({min(wall100):.2f}-{max(wall100):.2f})",
        )
    )
    x300 = [_at("pole_curve_image_x300", n) for n in (8000, 16000, 24000)]
    found.append(
        (
            page,
            f"({x300[0]['mlp_gain']:+.2f}, the pole's pixels at {x300[0]['pole_probability']:.2f})"
            f", then the pole as at x1000 ({x300[1]['mlp_gain']:+.2f} after 16,000 and 24,000 "
            f"images, its pixels at {x300[1]['pole_probability']:.2f} and "
            f"{x300[2]['pole_probability']:.2f}), and the walls as poor "
            f"({x300[1]['wall_probability']:.2f}, {x300[2]['wall_probability']:.2f})",
        )
    )
    assert round(x300[1]["mlp_gain"], 2) == round(x300[2]["mlp_gain"], 2)
    heavy = _bench("simple-pole-range-x1000")["range-vae-simple-k16-small-objects-x1000"]
    recon_h = heavy["pole_reconstruction"]
    heavy_elbo = _sidecar("range-vae-simple-k16-small-objects-x1000")["losses"]["final_validation"]
    x20_elbo = _sidecar("range-vae-simple-k16-small-objects-x20")["losses"]["final_validation"]
    found += [
        (
            page,
            f"{_sidecar('range-vae-simple-k16-small-objects-x1000')['training']['images_seen']:,}"
            " scans on one core",
        ),
        (
            page,
            f"ends at {heavy['pole_information']['mlp']['gain']:+.2f} (x20: "
            f"{x20_fresh['pole_information']['mlp']['gain']:+.2f}), with the pole's beams within "
            f"{recon_h['pole_range_error']:.2f} m and the others {recon_h['other_range_error']:.2f}"
            f" m off (x20: {x20_fresh['pole_reconstruction']['pole_range_error']:.2f} / "
            f"{x20_fresh['pole_reconstruction']['other_range_error']:.2f} m; MSE "
            f"{heavy['mse']['mean']:.0f} against {x20_fresh['mse']['mean']:.0f})",
        ),
        (page, f"-ELBO {heavy_elbo:+,.0f} nats per scan against {x20_elbo:+,.0f} for x20)"),
        (
            page,
            f"({info['mlp']['gain']:+.2f} after 16,000 images against "
            f"{heavy['pole_information']['mlp']['gain']:+.2f} after 128,000 scans)",
        ),
    ]
    scratch, tune = _curve("pole_curve_image_scratch"), _curve("pole_curve_image")
    x100 = _curve("pole_curve_image_x100")
    pole_x100 = [r["pole_probability"] for r in x100]
    chance_x100 = [r["near_pole_chance"] for r in x100]
    found += [
        (
            page,
            f"(MLP gain {_at('pole_curve_image_scratch', 56021)['mlp_gain']:+.2f} at 56,000 "
            "images)",
        ),
        (
            page,
            f"no further at {int(scratch[-1]['images_seen']):,} images (last column: MLP gain "
            f"{scratch[-1]['mlp_gain']:+.2f}, pole probability "
            f"{scratch[-1]['pole_probability']:.3f})",
        ),
        (
            page,
            f"({min(pole_x100):.2f}-{max(pole_x100):.2f} against "
            f"{tune[0]['pole_probability']:.3f})",
        ),
        (
            page,
            f"(chance {_at('pole_curve_image_scratch', 56021)['near_pole_chance']:.2f} -> "
            f"{np.median(chance_x100):.2f})",
        ),
    ]
    soft = _curve("pole_curve_image_soft3")
    gap = [r["near_pole_fraction"] - r["near_pole_chance"] for r in soft]
    late = [r["mlp_gain"] for r in soft if r["images_seen"] >= 32000]
    ratio = [r["pole_probability"] / r["wall_probability"] for r in soft]
    assert all(later < earlier for earlier, later in itertools.pairwise(ratio))
    assert round(min(late), 2) == round(max(late), 2)
    found += [
        (page, f"halo around every obstacle (chance {soft[0]['near_pole_chance']:.2f})"),
        (page, f"(the gap to chance grows from {gap[0]:.2f} to {gap[-1]:.2f},"),
        (page, f"(MLP gain {late[0]:+.2f} from 32,000 images on,"),
        (
            page,
            f"({soft[-1]['pole_probability']:.2f} against {soft[-1]['wall_probability']:.2f} at "
            f"{int(soft[-1]['images_seen']):,} images, a ratio of {ratio[-1]:.2f}",
        ),
    ]
    warm = _curve("pole_curve_image_warmup20k")
    shares = [r["pole_probability"] / r["wall_probability"] for r in warm]
    assert all(later < earlier for earlier, later in itertools.pairwise(shares))
    found.append(
        (
            page,
            "(" + ", ".join(f"{s:.2f}" for s in shares) + f" at {int(warm[-1]['images_seen']):,}"
            f" images), and no probe reads the pole from the latent (MLP gain "
            f"{warm[-1]['mlp_gain']:+.2f})",
        )
    )
    coord = _at("pole_curve_image_coord_x100", 8000)
    found.append(
        (
            page,
            f"(MLP {coord['mlp_gain']:+.2f}), a haze ({coord['pole_probability']:.3f} at the "
            f"pole's pixels, {coord['wall_probability']:.3f} at walls, samples near the pole "
            f"{coord['near_pole_fraction']:.2f} against a chance of {coord['near_pole_chance']:.2f}"
            f"), where the x1000 run without them was at {a['mlp_gain']:+.2f}",
        )
    )
    return found


def _curves(folder: str) -> list[dict]:
    """``results/<folder>/curves.csv`` as the experiment's report reads it (numbers, not
    strings)."""
    return [
        {
            **r,
            "seed": int(r["seed"]),
            "steps": int(r["steps"]),
            "success_rate": float(r["success_rate"]),
        }
        for r in _csv(f"results/{folder}/curves.csv")
    ]


def _at_steps(folder: str, setup: str, other: str, last: int) -> dict:
    """``setup`` against ``other`` over the five epochs up to ``last`` env steps (the late
    success test of the experiment's report, at an earlier budget)."""
    from lidar_nav_envs.experiment.reporting import late_success_test, success_by_seed
    from lidar_nav_envs.success import LATE_EPOCHS

    rows = _curves(folder)
    steps = [last - 2000 * k for k in reversed(range(LATE_EPOCHS))]
    return late_success_test(success_by_seed(rows, setup), success_by_seed(rows, other), steps)


def _after_solving(folder: str, setup: str) -> tuple[int, int, list[float]]:
    """``(below, epochs, means)``: of a setup's seed-epochs after each seed first solved the
    task, how many fall below the solved success and how many there are; each seed's mean
    success over them."""
    from lidar_nav_envs.experiment.reporting import success_by_seed
    from lidar_nav_envs.success import SOLVED_SUCCESS

    below, epochs, means = 0, 0, []
    for curve in success_by_seed(_curves(folder), setup).values():
        values = [curve[n] for n in sorted(curve)]
        first = next(i for i, v in enumerate(values) if v >= SOLVED_SUCCESS)
        rest = values[first + 1 :]
        below += sum(v < SOLVED_SUCCESS for v in rest)
        epochs += len(rest)
        means.append(_mean(rest))
    return below, epochs, means


def _epoch_means(folder: str, setup: str) -> list[float]:
    """A setup's success per epoch, the mean over its seeds (epoch 1 first)."""
    from lidar_nav_envs.experiment.reporting import success_by_seed

    curves = list(success_by_seed(_curves(folder), setup).values())
    return [_mean([c[n] for c in curves]) for n in sorted(curves[0])]


def _wall(folder: str, setup: str, seed: int) -> tuple[float, float]:
    """``(minutes, seconds per epoch)`` of a run's wall time, from its evaluations.csv (the
    seeds of a stack share one)."""
    rows = _csv(f"results/{folder}/{setup}/seed-{seed}/evaluations.csv")
    total = float(rows[-1]["wall_seconds"])
    return total / 60, total / len(rows)


def _first_at(folder: str, setup: str, level: float) -> list[int]:
    from lidar_nav_envs.experiment.reporting import success_by_seed

    curves = success_by_seed(_curves(folder), setup)
    return [next(i + 1 for i, n in enumerate(sorted(c)) if c[n] >= level) for c in curves.values()]


def _listed(values) -> str:
    """``a, b and c``."""
    words = [str(v) for v in values]
    return ", ".join(words[:-1]) + " and " + words[-1]


def _experiment_figures() -> list[tuple[str, str]]:
    """``(page, text)``: docs/results/experiment.md's seed-epoch counts, comparisons at 60,000
    steps and wall times, from the experiments' curves.csv and evaluations.csv."""
    page = "docs/results/experiment.md"
    latent, ten = "experiment_latent", "experiment_latent_10seeds"
    pole, image, control = (
        "range-vae-small-objects",
        "image-vae-small-objects",
        "learned-pole-blind",
    )
    s, t = _summary(latent), _summary(ten)
    at60 = {name: _at_steps(latent, name, control, 60000) for name in (pole, "range-vae")}
    first = _epochs(latent, pole)
    found = [
        (page, f"; {2000 * min(first):,}-{2000 * max(first):,} steps)"),
        (
            page,
            f"(late success {_mean(at60[pole]['a_late_success']):.2f}, "
            f"{at60[pole]['difference']:.2f} above the control then, {_p(at60[pole]['welch_p'])})",
        ),
        (
            page,
            f"(late success {_mean(at60[pole]['b_late_success']):.2f} both at 60,000 and at "
            f"120,000 steps)",
        ),
        (
            page,
            f"late success {_mean(at60['range-vae']['a_late_success']):.2f} at 60,000 steps, "
            f"{-at60['range-vae']['difference']:.2f} *below* the control then "
            f"({_p(at60['range-vae']['welch_p'])})",
        ),
        (page, f"and the pole-carrying latent at {_mean(at60[pole]['a_late_success']):.2f}"),
        (page, f"at the same budget ({_mean(at60['range-vae']['a_late_success']):.2f})"),
    ]
    assert round(_mean(at60[pole]["b_late_success"]), 2) == round(
        _mean(_against(latent, pole)["control_late_success"]), 2
    )
    below, epochs, means = _after_solving(latent, image)
    below_r, epochs_r, means_r = _after_solving(latent, pole)
    found += [
        (
            page,
            f"its mean success is {min(means):.2f}-{max(means):.2f} per seed (the range "
            f"latent's: {min(means_r):.2f}-{max(means_r):.2f})",
        ),
        (
            page,
            f"{below} of its {epochs} seed-epochs after first solving fall below 0.9, against "
            f"{below_r} of {epochs_r} for the range latent",
        ),
        (
            page,
            f"the oracle observation: epochs {_span(_epochs(latent, 'oracle-observation'))}; "
            f"the pole-carrying range latent: {_span(first)})",
        ),
        (
            page,
            f"first at 0.8 after epochs {_listed(_first_at(latent, 'no-pretraining', 0.8))} "
            "(the pole-carrying range latent: "
            + ", ".join(map(str, _first_at(latent, pole, 0.8)))
            + ")",
        ),
    ]
    scratch = _against(latent, "no-pretraining")
    same = _at_steps(latent, pole, "no-pretraining", scratch["steps"][-1])
    found.append(
        (
            page,
            f"at the same steps ({_mean(same['a_late_success']):.2f}; "
            f"{-same['difference']:+.2f}, Welch {_p(same['welch_p'])})",
        )
    )
    oracle = [2000 * e for e in _epochs(latent, "oracle-observation")]
    found.append((page, f"at {min(oracle):,}-{max(oracle):,})"))
    found.append(
        (
            page,
            f"solves the task in {_span(_epochs(latent, 'oracle-observation'))} epochs "
            f"({s['oracle-observation']['seeds_solved']}/{s['oracle-observation']['seeds']} seeds",
        )
    )
    below, epochs, _ = _after_solving(ten, image)
    below_r, epochs_r, _ = _after_solving(ten, pole)
    last = _against(ten, pole)["steps"][-1]
    pair = _at_steps(ten, image, pole, last)
    means = _epoch_means(ten, image)
    means_r = _epoch_means(ten, pole)
    dip = means[3:14]
    assert all(m >= 0.9 for m in means[14:20]) and all(m < 0.9 for m in dip)
    found += [
        (
            page,
            f"first reaches 0.9 at epoch {_span(_epochs(ten, image))} on every seed (the range "
            f"latent: epochs {_span(_epochs(ten, pole))})",
        ),
        (
            page,
            f"(sd {_sd(t[pole]['late_success'])}; {pair['difference']:+.3f}, Welch "
            f"{_p(pair['welch_p'])})",
        ),
        (
            page,
            f"{below} of the image latent's {epochs} seed-epochs after first solving fall below "
            f"0.9, {below_r} of the range latent's {epochs_r}",
        ),
        (
            page,
            f"is {means[1]:.2f} at epoch 2, falls to {min(dip):.2f}-{max(dip):.2f} over epochs "
            f"4-14 and is back above 0.9 from epoch 15 ({_mean(means[20:]):.2f} on average over "
            f"epochs 21-60); the range agent's mean success climbs from {means_r[1]:.2f} at epoch "
            f"2 to {means_r[19]:.2f} at epoch 20 and {_mean(means_r[20:]):.2f} on average over "
            "epochs 21-60",
        ),
    ]
    (end_to_end,) = [
        row
        for row in json_file("results/training_speed.json")["results"]
        if row["setup"] == "no-pretraining"
    ]
    update = end_to_end["update_ms"] / 1000
    found.append(
        (
            page,
            f"{1000 * update:.0f} ms per batch-256 update on one core "
            "(`results/training_speed.md`), so "
            f"16,000 steps would take {16000 * update / 3600:.1f} hours per seed",
        )
    )
    minutes, per_epoch = _wall(latent, image, 0)
    found.append(
        (
            page,
            f"{minutes:.0f} minutes for the image latent's three seeds to 120,000 steps (its "
            f"encoder in fp32, about {per_epoch:.0f} s per epoch), "
            f"{_wall(latent, 'range-vae-x1000', 0)[0]:.0f} minutes for the x1000 range latent's",
        )
    )
    minutes, per_epoch = _wall(ten, image, 3)
    found.append(
        (
            page,
            f"(the image latent's seven seeds about {per_epoch:.0f} s an epoch, {minutes:.0f} "
            f"minutes; the range latent's {_wall(ten, pole, 3)[1]:.0f} s)",
        )
    )
    return found


def _example_record(steps: int) -> dict[str, str]:
    """What ``examples/train_td3.py --steps N`` printed and the CPU time it took, from its
    record in results/train_td3/."""
    text = (ROOT / "results" / "train_td3" / f"steps-{steps}.md").read_text()
    success = re.search(r"^(success rate over .*?): (\S+ \[\S+, \S+\])", text, re.M)
    references = re.search(r"^reference agents on the same episodes: (.*)$", text, re.M)
    user = re.search(r"user ([\d.]+) s, system ([\d.]+) s", text)
    return {
        "success": f"{success[1]}: {success[2]}",
        "references": references[1],
        "cpu": f"{float(user[1]) + float(user[2]):.0f} s",
    }


def _training_figures() -> list[tuple[str, str]]:
    """``(page, text)``: what docs/training.md says the stable-baselines3 example printed, from
    its records; its reference agents are those of the committed ``lidar-nav evaluate`` record
    on the same first 100 episodes."""
    from lidar_nav_envs.experiment.reporting import REFERENCE_NAMES

    record = _example_record(3000)
    evaluated = json_file("results/reference_agents/SimpleRoom-v0.json")
    assert evaluated["seed"] == 10_000 and evaluated["backend"] == "analytic"
    first = {
        REFERENCE_NAMES[name]: row["outcomes"][:100].count("reached") / 100
        for name, row in evaluated["references"].items()
    }
    for name, rate in first.items():
        assert f"{name} {rate:.2f}" in record["references"], (name, record["references"])
    page = "docs/training.md"
    return [
        (page, f"`--steps 3000` printed `{record['success']}`"),
        (page, f"on the same episodes at {record['references']}"),
        (page, f"after {record['cpu']} of CPU time"),
    ]


def _speed_figures() -> list[tuple[str, str]]:
    """``(page, text)``: the speed figures in the prose of docs/vector-env.md and
    docs/speed.md, from results/vector_env.json and results/rl_engine_native_env.json."""
    vector = json_file("results/vector_env.json")
    rate = {(c["env_id"], c["mode"]): c["env_steps_per_second"] for c in vector["cases"]}
    envs = ("SimpleRoom-v0", "ClutteredRoom-v0")
    processes = vector["processes"]
    found = []
    for env in envs:
        native, sync = rate[env, "vector_entry_point"], rate[env, "sync"]
        rounds = [r[f"{env}/vector_entry_point/64"] / r[f"{env}/sync/64"] for r in vector["rounds"]]
        found.append(("docs/vector-env.md", f"| {env} | {native:,.0f}"))
        found.append(("docs/vector-env.md", f"| {sync:,.0f} | {native / sync:.1f}x"))
        if env == "SimpleRoom-v0":
            found.append(
                (
                    "docs/vector-env.md",
                    "(rounds: "
                    + ", ".join(
                        f"{r[f'{env}/vector_entry_point/64']:,.0f}" for r in vector["rounds"]
                    )
                    + f") | {sync:,.0f} | {native / sync:.1f}x (rounds: "
                    + ", ".join(f"{x:.1f}" for x in rounds)
                    + ")",
                )
            )
    step = {env: processes * 1e6 / rate[env, "vector_entry_point"] for env in envs}
    sync_step = {env: processes * 1e6 / rate[env, "sync"] for env in envs}
    floor = vector["floor_us_per_env_step"]
    bound = {env: floor[env]["scan"] + floor[env]["noise"] for env in envs}
    shares = vector["profile_shares"]

    def share(env: str, part: str) -> str:
        (key,) = [k for k in shares[env] if k.startswith(part)]
        return f"{100 * shares[env][key]:.0f} %"

    def both(values: dict, form: str) -> str:
        return " / ".join(format(values[env], form) for env in envs)

    found += [
        (
            "docs/vector-env.md",
            f"takes {both(step, '.1f')} us; the compiled scan alone "
            f"{both({e: floor[e]['scan'] for e in envs}, '.1f')} us and one batch of the sensor's "
            f"Gaussian draws {both({e: floor[e]['noise'] for e in envs}, '.1f')} us (the "
            f"arithmetic floor, {both(bound, '.1f')} us: the step is "
            + " / ".join(f"{step[e] / bound[e]:.1f}x" for e in envs)
            + " the floor)",
        ),
        (
            "docs/vector-env.md",
            f"cProfile puts the noise at {share(envs[0], 'sensor noise')} / "
            f"{share(envs[1], 'sensor noise')}, resets at {share(envs[0], 'resets')} / "
            f"{share(envs[1], 'resets')} and the scans at {share(envs[0], 'scans')} / "
            f"{share(envs[1], 'scans')}",
        ),
        (
            "docs/vector-env.md",
            f"spends {both(sync_step, '.0f')} us per env step in each process, so 10x means "
            f"{both({e: sync_step[e] / 10 for e in envs}, '.1f')} us per native env step",
        ),
        (
            "docs/vector-env.md",
            f"SimpleRoom's floor alone, the scan kernel and numpy's Gaussian draws, is "
            f"{bound[envs[0]]:.1f} us",
        ),
        (
            "docs/vector-env.md",
            f"(cProfile: {share(envs[1], 'resets')} of its {step[envs[1]]:.0f} us step)",
        ),
    ]
    lengths = {(c["env_id"], c["mode"]): c["mean_episode_length"] for c in vector["cases"]}
    found += [
        (
            "docs/vector-env.md",
            f"(an episode is {lengths[envs[0], 'vector_entry_point']:.0f} steps)",
        ),
        ("docs/vector-env.md", f"({lengths[envs[1], 'vector_entry_point']:.0f} steps: its"),
        (
            "docs/vector-env.md",
            f"to {rate[envs[0], 'vector_entry_point']:,.0f} env steps/s on two cores",
        ),
    ]
    engine = json_file("results/rl_engine_native_env.json")["throughput"]
    rows = {(r["setup"], r["vector_env"]): r for r in engine}

    def env_share(row: dict) -> str:
        parts = [row[k] for k in ("env_ms", "encoding_ms", "update_ms", "rest_ms")]
        return f"{100 * row['env_ms'] / sum(parts):.0f} % ({row['env_ms']:.2f} ms)"

    def ratio(setup: str, vector_env: str) -> str:
        mine = rows[setup, vector_env]["aggregate_steps_per_second"]
        return f"{mine / rows[setup, '']['aggregate_steps_per_second']:.1f}x"

    native = [rows[s, "native"] for s in ("range-vae", "oracle")]
    updates = [r["update_ms"] for r in engine if r["vector_env"]]
    totals = [sum(r[k] for k in ("env_ms", "encoding_ms", "update_ms", "rest_ms")) for r in native]
    for page in ("docs/speed.md", "docs/vector-env.md"):
        found.append(
            (
                page,
                f"from {env_share(rows['range-vae', 'sync'])} on `SyncVectorEnv` to "
                f"{env_share(rows['range-vae', 'native'])} on the native env with the range "
                f"latent, and from {env_share(rows['oracle', 'sync'])} to "
                f"{env_share(rows['oracle', 'native'])} with the oracle",
            )
        )
        found.append((page, f"gradient updates ({min(updates):.1f}-{max(updates):.1f} ms"))
    found += [
        (
            "docs/vector-env.md",
            f"the engine ran {ratio('range-vae', 'native')} and {ratio('oracle', 'native')} "
            f"stable-baselines3's aggregated env steps/s ({ratio('range-vae', 'sync')} and "
            f"{ratio('oracle', 'sync')} on `SyncVectorEnv`",
        ),
        (
            "docs/vector-env.md",
            f"of about {min(totals):.1f}-{max(totals):.1f} ms an env step) and, with the latent, "
            f"the encoder ({rows['range-vae', 'native']['encoding_ms']:.2f} ms)",
        ),
    ]
    return found


RESULTS_FIGURES = (
    _results_figures()
    + _table_one_figures()
    + _pole_figures()
    + _experiment_figures()
    + _training_figures()
    + _speed_figures()
)


@pytest.mark.parametrize(
    ("page", "text"), RESULTS_FIGURES, ids=[f"{p}:{t[:40]}" for p, t in RESULTS_FIGURES]
)
def test_a_results_page_says_what_its_results_file_says(page, text):
    prose = _plain((ROOT / page).read_text())
    assert _plain(text) in prose, f"{page} does not say, as its results file does: {text!r}"
