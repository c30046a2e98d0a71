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


ELSEWHERE_OWNED = {
    "docs/benchmarking.md": "its pole-curve example reads runs/my-vae, made by no command there",
}
"""Pages whose walk fails on a part being rewritten in another change (issue 41)."""


@pytest.mark.parametrize("page", SHELL_PAGES, ids=_ids(SHELL_PAGES))
def test_the_shell_commands_of_a_page_run_in_order(page, example_help, request):
    where = page.relative_to(ROOT).as_posix()
    if where in ELSEWHERE_OWNED:
        request.applymarker(pytest.mark.xfail(reason=ELSEWHERE_OWNED[where], strict=False))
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


RESULTS_FIGURES = _results_figures()


@pytest.mark.parametrize(
    ("page", "text"), RESULTS_FIGURES, ids=[f"{p}:{t[:40]}" for p, t in RESULTS_FIGURES]
)
def test_a_results_page_says_what_its_results_file_says(page, text):
    prose = " ".join((ROOT / page).read_text().split())
    assert text in prose, f"{page} does not say, as its results file does: {text!r}"
