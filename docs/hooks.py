"""mkdocs hooks of the documentation site (``hooks:`` in mkdocs.yml): what the site generates at
build time, so that it cannot drift from the code and the results.

- **Figures**: every PNG under ``results/`` is copied into the site at its repository path, so a
  page shows one as ``![...](/results/main_job/learning_curve.png)`` (mkdocs.yml resolves
  absolute links from the site's root; the repository keeps one copy of each figure).
- ``<!-- include PATH -->``: the file at ``PATH`` (from the repository root), its headings moved
  two levels down (``shift=N`` for another depth). The results files the jobs and speed scripts
  write, with the commands that made them, are shown this way rather than copied into prose.
- ``<!-- generated: bundled-models -->``: the table of bundled models and one model card each,
  from the JSON sidecars in ``pretrained/`` (read through ``lidar_nav_envs.pretrained``).
- ``<!-- generated: cli-reference -->``: every ``lidar-nav`` command, its description, example
  and flags with their help and defaults, from ``lidar_nav_envs.cli.build_parser()``.
- ``<!-- generated: quickstart -->``: the README's first code block (set-up and the main job,
  then the tests), so the quick start stands in one place.
- ``<!-- generated: reference-agents -->``: the reference agents' success rates with their 95 %
  intervals, the episodes and seed, and the command that measured them, from the records
  ``lidar-nav evaluate --out`` wrote in ``results/reference_agents/``.
- ``<!-- pole-curve PATH -->``: the table of a ``pole_curve.csv`` written by ``lidar-nav
  pole-curve`` (one column per weight snapshot), so a study that goes on shows its latest rows.
- Pages that other work adds (:data:`PENDING_PAGES`) are left out of the navigation while their
  file does not exist yet.

The generating functions take and return plain strings (no mkdocs import at module level), so
``tests/test_docs.py`` checks them without mkdocs installed.
"""

from __future__ import annotations

import argparse
import os
import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
FIGURES = "results"
API_TREE = ROOT / "build" / "docs-api"
"""Where mkdocstrings reads the package (mkdocs.yml ``paths``): ``lidar_nav_envs`` as installed,
with ``wrappers/`` and ``pretrained/`` inside it (``package-dir`` in pyproject.toml maps them
there; griffe, which reads the source without importing it, does not follow that mapping)."""
MAPPED = {"wrappers": "wrappers", "pretrained": "pretrained"}
PENDING_PAGES = frozenset({"vector-env.md", "rl-libraries.md"})
"""Pages listed in the navigation that are written elsewhere; left out until they exist."""

INCLUDE = re.compile(r"^<!--\s*include\s+(?P<path>\S+)(?:\s+shift=(?P<shift>\d))?\s*-->\s*$", re.M)
GENERATED = re.compile(r"^<!--\s*generated:\s*(?P<name>[\w-]+)\s*-->\s*$", re.M)
POLE_CURVE = re.compile(r"^<!--\s*pole-curve\s+(?P<path>\S+)\s*-->\s*$", re.M)
FENCE = re.compile(r"^\s*(```|~~~)")


def build_api_tree(target: Path = API_TREE) -> Path:
    """``target/lidar_nav_envs``: links to the package's files and to the mapped folders."""
    package = target / "lidar_nav_envs"
    package.mkdir(parents=True, exist_ok=True)
    wanted = {entry.name: entry for entry in (ROOT / "lidar_nav_envs").iterdir()}
    wanted.update({name: ROOT / folder for name, folder in MAPPED.items()})
    wanted.pop("__pycache__", None)
    for link in package.iterdir():
        if link.name not in wanted or not link.is_symlink() or link.resolve() != wanted[link.name]:
            link.unlink() if link.is_symlink() or link.is_file() else None
    for name, source in wanted.items():
        if not (package / name).exists():
            (package / name).symlink_to(source)
    return target


build_api_tree()  # at import: mkdocs loads the hooks before mkdocstrings reads ``paths``


# --- mkdocs events ---------------------------------------------------------------------------


def on_config(config: Any, **kwargs: Any) -> Any:
    docs = Path(config["docs_dir"])
    if config.get("nav"):
        config["nav"] = _without_missing(config["nav"], docs)
    return config


def on_files(files: Any, config: Any, **kwargs: Any) -> Any:
    from mkdocs.structure.files import File

    for path in sorted((ROOT / FIGURES).rglob("*.png")):
        uri = path.relative_to(ROOT).as_posix()
        if files.get_file_from_path(uri) is None:
            files.append(File(uri, str(ROOT), config["site_dir"], config["use_directory_urls"]))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any, **kwargs: Any) -> str:
    return expand(markdown, where=page.file.src_uri)


# --- what the events do ----------------------------------------------------------------------


def _without_missing(nav: Any, docs: Path) -> Any:
    """``nav`` without entries naming a :data:`PENDING_PAGES` file that is not in ``docs``."""
    if isinstance(nav, list):
        kept = [_without_missing(item, docs) for item in nav]
        return [item for item in kept if item is not None]
    if isinstance(nav, dict):
        kept = {key: _without_missing(value, docs) for key, value in nav.items()}
        return {key: value for key, value in kept.items() if value is not None} or None
    if isinstance(nav, str) and nav in PENDING_PAGES and not (docs / nav).exists():
        return None
    return nav


def expand(markdown: str, where: str = "a page") -> str:
    """``markdown`` with its include and generated markers replaced."""

    def include(match: re.Match) -> str:
        path = ROOT / match["path"]
        if not path.is_file():
            raise FileNotFoundError(f"{where}: <!-- include {match['path']} -->: no such file")
        return shift_headings(path.read_text(), int(match["shift"] or 2))

    def generated(match: re.Match) -> str:
        makers = {
            "bundled-models": bundled_models,
            "cli-reference": cli_reference,
            "quickstart": quickstart,
            "reference-agents": reference_agents,
        }
        if match["name"] not in makers:
            raise ValueError(f"{where}: unknown generated section {match['name']!r}")
        return makers[match["name"]]()

    def curve(match: re.Match) -> str:
        path = ROOT / match["path"]
        if not path.is_file():
            raise FileNotFoundError(f"{where}: <!-- pole-curve {match['path']} -->: no such file")
        return pole_curve_table(path.read_text())

    markdown = INCLUDE.sub(include, markdown)
    return POLE_CURVE.sub(curve, GENERATED.sub(generated, markdown))


def shift_headings(markdown: str, levels: int) -> str:
    """Every ATX heading of ``markdown`` (outside code blocks) ``levels`` levels deeper."""
    lines, fenced = [], False
    for line in markdown.splitlines():
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced and re.match(r"#{1,6} ", line):
            line = "#" * levels + line
        lines.append(line)
    return "\n".join(lines) + "\n"


def _cell(text: Any) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


# --- the quick start and the reference agents ---------------------------------------------

README = ROOT / "README.md"
REFERENCE_AGENTS = ROOT / "results" / "reference_agents"


def quickstart(readme: str | None = None) -> str:
    """The first fenced block of the README (its quick start), fence included."""
    text = README.read_text() if readme is None else readme
    match = re.search(r"^```[^\n]*\n.*?^```\s*$", text, re.M | re.S)
    if match is None:
        raise ValueError("README.md has no code block to take the quick start from")
    return match.group(0) + "\n"


def reference_agents(folder: Path = REFERENCE_AGENTS) -> str:
    """One row per ``lidar-nav evaluate --out`` record in ``folder``: each reference agent's
    success rate and 95 % interval on the record's episodes, then the commands."""
    import json

    from lidar_nav_envs.agents import REFERENCE_AGENTS as AGENTS
    from lidar_nav_envs.experiment.reporting import REFERENCE_NAMES

    paths = sorted(folder.glob("*.json"), key=lambda path: ("Simple" not in path.name, path.name))
    records = [json.loads(path.read_text()) for path in paths]
    if not records:
        raise FileNotFoundError(f"no reference-agent records in {folder}")
    header = " | ".join(REFERENCE_NAMES[name] for name in AGENTS)
    lines = [
        f"| env (episodes, seed) | {header} |",
        "|---|" + "---:|" * len(AGENTS),
    ]
    for record in records:
        rates = []
        for name in AGENTS:
            row = record["references"][name]
            low, high = row["success_interval"]
            rates.append(f"{row['success_rate']:.2f} [{low:.2f}, {high:.2f}]")  # as evaluate prints
        lines.append(
            f"| `{record['env_id']}` ({record['episodes']} episodes from seed "
            f"{record['seed']:,}, {record['backend']}) | " + " | ".join(rates) + " |"
        )
    lines += ["", "Measured with:", "", "```bash"]
    lines += [record["command"] for record in records]
    lines += ["```", ""]
    return "\n".join(lines)


# --- pole curves ----------------------------------------------------------------------------


def pole_curve_table(csv_text: str) -> str:
    """A pole curve's CSV as a table: one column per snapshot, one row per metric."""
    import csv
    import io
    import math

    rows = list(csv.DictReader(io.StringIO(csv_text)))
    if not rows:
        raise ValueError("an empty pole curve")

    def number(row: dict, key: str) -> float:
        try:
            return float(row.get(key, "nan"))
        except ValueError:
            return math.nan

    def cells(render) -> str:
        return " | ".join(render(row) for row in rows)

    lines = [
        "| images seen | " + cells(lambda r: f"{int(number(r, 'images_seen')):,}") + " |",
        "|---|" + "---:|" * len(rows),
        "| p(occupied) pole / wall pixels | "
        + cells(
            lambda r: f"{number(r, 'pole_probability'):.3f} / {number(r, 'wall_probability'):.2f}"
        )
        + " |",
        "| sample near pole (chance) | "
        + cells(
            lambda r: f"{number(r, 'near_pole_fraction'):.2f} ({number(r, 'near_pole_chance'):.2f})"
        )
        + " |",
    ]
    if not all(math.isnan(number(r, "pole_range_error")) for r in rows):
        lines.append(
            "| range error pole / other beams (m) | "
            + cells(
                lambda r: (
                    f"{number(r, 'pole_range_error'):.2f} / {number(r, 'other_range_error'):.2f}"
                )
            )
            + " |"
        )
    active = "active_dims" in rows[0]
    lines.append(
        f"| MLP gain{' (active dimensions)' if active else ''} | "
        + cells(
            lambda r: (
                f"{number(r, 'mlp_gain'):+.2f}"
                + (f" ({int(number(r, 'active_dims'))})" if active else "")
            )
        )
        + " |"
    )
    return "\n".join(lines) + "\n"


# --- bundled models --------------------------------------------------------------------------


def _thousands(value: Any) -> str:
    return f"{value:,}" if isinstance(value, int) else str(value)


def _trained_on(dataset: dict) -> str:
    env = dataset.get("env_id", "?")
    scans = f"{_thousands(dataset.get('num_scans', '?'))} scans"
    if dataset.get("source"):
        return f"{env}: {dataset['source']}, {scans}"
    rooms, trajectories = dataset.get("rooms", "?"), dataset.get("trajectories_per_room", "?")
    steps = dataset.get("max_steps")
    return f"{env}: {rooms} rooms x {trajectories} trajectories (at most {steps} steps), {scans}"


def _epochs(training: dict) -> str:
    epochs = training.get("epochs_completed")
    return "<1" if epochs == 0 else str(epochs)


def _validation(losses: dict) -> str:
    value = losses.get("final_validation")
    return f"{value:.0f}" if isinstance(value, (int, float)) else "–"


def bundled_models() -> str:
    """The models table and one card per bundled model, from their sidecars."""
    from lidar_nav_envs.pretrained import list_models, metadata

    names = list_models()
    rows = [
        "| name | input | k | beta | trained on | images seen (full epochs) | "
        "validation -ELBO (nats/scan) |",
        "|---|---|---:|---:|---|---:|---:|",
    ]
    cards = []
    for name in names:
        meta = metadata(name)
        training, losses = meta.get("training", {}), meta.get("losses", {})
        rows.append(
            f"| [`{name}`](#{name}) | {meta['input_kind']} | {meta['latent_dim']} | "
            f"{meta.get('beta', 1):g} | {_cell(_trained_on(meta.get('dataset', {})))} | "
            f"{_thousands(training.get('images_seen', '?'))} ({_epochs(training)}) | "
            f"{_validation(losses)} |"
        )
        cards.append(model_card(name, meta))
    return "\n".join([*rows, "", *cards])


def model_card(name: str, meta: dict) -> str:
    """One model's card: what it is, what it was trained on and how, its losses, pole metrics,
    weights and the command that exported it, all read from its sidecar."""
    dataset, training = meta.get("dataset", {}), meta.get("training", {})
    losses, weights = meta.get("losses", {}), meta.get("weights", {})
    lidar = dataset.get("lidar", {})
    splits = dataset.get("split_rooms", {})
    facts = [
        (
            "architecture",
            f"`{meta.get('architecture')}`, input `{meta['input_kind']}`, "
            f"latent size {meta['latent_dim']}, beta {meta.get('beta', 1):g}",
        ),
        ("trained on", _trained_on(dataset)),
        ("split (rooms or blocks)", ", ".join(f"{k} {v}" for k, v in splits.items()) or "–"),
        ("dataset seed", dataset.get("seed", "–")),
        (
            "sensor",
            f"{lidar.get('num_beams', '?')} beams over {lidar.get('fov_deg', '?')} "
            f"degrees, {lidar.get('max_range', '?')} m, noise std "
            f"{lidar.get('range_noise_std', '?')} m, "
            f"dropout {lidar.get('dropout_probability', '?')}",
        ),
        (
            "training",
            ", ".join(
                f"{key.replace('_', ' ')} {_thousands(value)}"
                for key, value in training.items()
                if value is not None
            ),
        ),
    ]
    unit = losses.get("unit", "")
    for key, value in losses.items():
        if key != "unit" and value is not None:  # a snapshot has no epoch's train loss
            facts.append((key.replace("_", " "), f"{value:.1f} {unit}"))
    facts.append(
        (
            "weights",
            f"`{weights.get('file')}`, {weights.get('dtype')}, "
            f"{_thousands(weights.get('bytes'))} bytes",
        )
    )
    facts.append(("sha256", f"`{weights.get('sha256')}`"))
    lines = [f"### `{name}` {{ #{name} }}", "", "| | |", "|---|---|"]
    lines += [f"| {label} | {_cell(value)} |" for label, value in facts]
    lines.append("")
    if meta.get("notes"):
        lines += [f"*Notes (from the sidecar):* {meta['notes']}", ""]
    if meta.get("pole_metrics"):
        lines += _pole_lines(meta["pole_metrics"])
    if meta.get("command"):
        lines += ["Exported with:", "", "```bash", meta["command"], "```", ""]
    return "\n".join(lines)


def _pole_lines(pole: dict) -> list[str]:
    recon, info = pole.get("reconstruction", {}), pole.get("information", {})

    def get(block: dict, *keys: str) -> Any:
        for key in keys:
            block = block.get(key, {}) if isinstance(block, dict) else {}
        return block if isinstance(block, (int, float)) else None

    def fmt(value: Any, digits: int = 3) -> str:
        return "–" if value is None else f"{value:.{digits}f}"

    mlp = [fmt(get(info, "mlp", part, "r2"), 2) for part in ("baseline", "latent", "combined")]
    gains = [
        f"{get(info, probe, 'gain'):+.2f}" if get(info, probe, "gain") is not None else "–"
        for probe in ("mlp", "ridge", "knn")
    ]
    rows = [
        (
            "p(occupied) at pole / wall pixels",
            f"{fmt(get(recon, 'pole_probability'))} / {fmt(get(recon, 'wall_probability'))}",
        ),
        (
            "sample within 0.3 m of the pole (chance)",
            f"{fmt(get(recon, 'near_pole_fraction'), 2)} "
            f"({fmt(get(recon, 'near_pole_chance'), 2)})",
        ),
    ]
    if get(recon, "pole_range_error") is not None:
        rows.append(
            (
                "range error, pole / other beams (m)",
                f"{fmt(get(recon, 'pole_range_error'), 2)} / "
                f"{fmt(get(recon, 'other_range_error'), 2)}",
            )
        )
    rows += [
        ("MLP R² baseline / latent / both", " / ".join(mlp)),
        ("gain: MLP, ridge, k-NN", ", ".join(gains)),
    ]
    lines = [
        "Pole metrics ([what they mean](benchmarking.md#does-the-encoder-carry-the-pole)):",
        "",
        "| | |",
        "|---|---|",
    ]
    lines += [f"| {label} | {value} |" for label, value in rows]
    lines.append("")
    if pole.get("command"):
        lines += ["Measured with:", "", "```bash", pole["command"], "```", ""]
    return lines


# --- the CLI reference -----------------------------------------------------------------------


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _flag_rows(command: argparse.ArgumentParser) -> list[str]:
    formatter = command._get_formatter()
    rows = ["| flag | what it does |", "|---|---|"]
    for action in command._actions:
        if isinstance(action, argparse._HelpAction) or action.help == argparse.SUPPRESS:
            continue
        names = action.option_strings or [action.dest]
        value = ""
        if action.nargs != 0:
            value = formatter._format_args(action, action.dest.upper())
        flag = ", ".join(f"`{name}{' ' + value if value else ''}`" for name in names)
        text = formatter._expand_help(action) if action.help else ""
        rows.append(f"| {flag} | {_cell(text)} |")
    return rows


def cli_reference() -> str:
    """Every ``lidar-nav`` command from the parser the program itself builds."""
    from lidar_nav_envs.cli import build_parser

    os.environ.setdefault("COLUMNS", "100")
    parser = build_parser()
    lines = [parser.description or "", ""]
    names = list(_subcommands(parser))
    lines += ["| command | what it does |", "|---|---|"]
    for name, command in _subcommands(parser).items():
        first = _cell((command.description or "").split(". ")[0].rstrip("."))
        lines.append(f"| [`{name}`](#lidar-nav-{name}) | {first}. |")
    lines.append("")
    if parser.epilog:
        lines += ["```text", parser.epilog, "```", ""]
    for name in names:
        command = _subcommands(parser)[name]
        lines += [f"## `lidar-nav {name}` {{ #lidar-nav-{name} }}", ""]
        lines += [command.description or "", ""]
        lines += ["```text", command.format_usage().strip(), "```", ""]
        if command.epilog:
            example = command.epilog.split("\n", 1)[-1].strip()
            lines += ["Example:", "", "```bash", example, "```", ""]
        lines += [*_flag_rows(command), ""]
    return "\n".join(lines)
