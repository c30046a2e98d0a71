"""``lidar-nav``: the command line of lidar-nav-envs (nothing imports this package).

Each subcommand is a thin face over one library function. User errors (unknown names, missing
or damaged files, bad values) end in one line on stderr and exit code 2; anything else is a bug
and ends in a traceback with a request to report it (exit code 1).

One module per family of commands holds each command's flags beside its body: :mod:`.data`
(collect, import-scans), :mod:`.vae` (train-vae, export-vae, sweep-vae), :mod:`.encoders`
(models, bench-encoders, pole-curve), :mod:`.agents` (train, experiment) and :mod:`.watch`
(evaluate, rollout); :mod:`._common` holds what several of them share. This module builds the
parser and runs a command: the fast-CPU restart, the recorded command line and the one error
path.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import textwrap
import traceback
from collections.abc import Iterable

from gymnasium.error import DependencyNotInstalled

import lidar_nav_envs
from lidar_nav_envs.cli import agents, data, encoders, policy, vae, watch
from lidar_nav_envs.cli._common import CliError
from lidar_nav_envs.stopping import Stopped

PROGRAM = "lidar-nav"
DESCRIPTION = (
    "lidar-nav: gymnasium environments for 2D-lidar robot navigation, after the paper 'The "
    "Pitfall of More Powerful Autoencoders in Lidar-Based Navigation'. Record scan datasets, "
    "train occupancy-image and range VAEs on them, train TD3 agents on the VAEs' latents (or "
    "end to end), run the paper's experiment and benchmark encoders."
)
EPILOG = """\
a session from scans to agents:
  lidar-nav rollout --agent scripted-oracle          # watch a reference agent
  lidar-nav collect --preset simple --out data/simple
  lidar-nav train-vae --model image --dataset data/simple --run-dir runs/image-vae
  lidar-nav train --obs latent --encoder image-vae-simple-k16
  lidar-nav experiment --seeds 3

'lidar-nav COMMAND --help' describes a command, its flags and their defaults."""

COMMANDS: dict[str, tuple[str, str]] = {
    **agents.COMMANDS,
    **data.COMMANDS,
    **encoders.COMMANDS,
    **policy.COMMANDS,
    **vae.COMMANDS,
    **watch.COMMANDS,
}
"""Each command's description and example, as its ``--help`` shows them (each family's
module holds its own)."""

USER_ERRORS: tuple[type[BaseException], ...] = (
    CliError,
    ValueError,  # the library's bad-input errors (configs, run folders, datasets, weights)
    OSError,  # missing, unreadable or unwritable files
    ImportError,  # an optional dependency that is not installed (the message says which)
    DependencyNotInstalled,  # the same, in gymnasium's words (readers, figures, models)
    FloatingPointError,  # a training run that diverged (the message says what to change)
)
"""What a command raises for bad input or a bad environment, rather than for a bug."""


RENAMED_FLAGS: dict[str, str] = {
    "--data": "--dataset",
    "--latent": "--latent-dim",
    "--output": "--out",
    "--envs": "--num-envs",
    "--gpus-per-task": "--gpus-per-job",
}
"""Flags that were renamed to the project's one word per idea (``docs/design.md``'s
vocabulary): an old one is refused in one line naming the new one, never aliased."""


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line on stderr (exit code 2), renamed flags refused
    by their new name, and no abbreviated flags (a prefix is not silently taken for a flag)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")

    def parse_known_args(self, args=None, namespace=None):  # type: ignore[override]
        for word in args or ():
            flag = word.partition("=")[0]
            if flag in RENAMED_FLAGS:
                self.error(f"{flag} is now called {RENAMED_FLAGS[flag]}; use that name")
        return super().parse_known_args(args, namespace)


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help with every flag's default shown (flags without one say in words what happens)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or not action.option_strings
            or default is None
            or default is False
            or default == []
            or default is argparse.SUPPRESS
        ):
            return text
        return f"{text} (default: %(default)s)"


def build_parser() -> argparse.ArgumentParser:
    """The ``lidar-nav`` parser: one subcommand per job, each described with an example."""
    parser = _Parser(
        prog=PROGRAM,
        description=textwrap.fill(DESCRIPTION, width=88),
        epilog=EPILOG,
        formatter_class=_HelpFormatter,
    )
    parser.add_argument(
        "--version",
        action="version",
        version=f"%(prog)s {lidar_nav_envs.__version__}",
        help="show the version",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    watch.add_rollout(commands)
    data.add_collect(commands)
    encoders.add_models(commands)
    data.add_import_scans(commands)
    vae.add_train_vae(commands)
    agents.add_train(commands)
    agents.add_experiment(commands)
    watch.add_evaluate(commands)
    encoders.add_bench_encoders(commands)
    vae.add_sweep_vae(commands)
    encoders.add_pole_curve(commands)
    vae.add_export_vae(commands)
    policy.add_export_policy(commands)
    _describe(commands)
    return parser


def _describe(commands) -> None:
    """Give every subcommand its description, example and help layout (from :data:`COMMANDS`)."""
    for name, command in commands.choices.items():
        description, example = COMMANDS[name]
        command.description = textwrap.fill(description, width=88)
        command.epilog = f"example:\n  {example}"
        command.formatter_class = _HelpFormatter


def _portable(argv: Iterable[str]) -> list[str]:
    """``argv`` with absolute paths made relative to the working folder (for records)."""

    def relative(word: str) -> str:
        flag, equals, value = word.partition("=") if word.startswith("--") else ("", "", word)
        if os.path.isabs(value):
            value = os.path.relpath(value)
        return f"{flag}{equals}{value}"

    return [relative(word) for word in argv]


def _one_line(error: BaseException) -> str:
    """The error's message on one line."""
    if isinstance(error, OSError) and error.strerror and error.filename:
        message = f"{error.strerror}: {error.filename}"
    else:
        message = str(error) or type(error).__name__
    return " ".join(message.split())


def main(argv: list[str] | None = None) -> int:
    """Run ``lidar-nav`` with ``argv`` (default: the process's arguments); the exit code.

    Commands that run torch first restart the process with a faster allocator and ask torch
    for huge pages (see ``--no-fast-cpu``), but only when ``argv`` is the process's own: a call
    with an explicit ``argv`` (a test, a script) leaves its process and environment as they
    are."""
    own_process = argv is None
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    if own_process and getattr(args, "fast_cpu", False) and not args.no_fast_cpu:
        from lidar_nav_envs._runtime import enable_huge_pages, reexec_with_fast_allocator

        reexec_with_fast_allocator("lidar_nav_envs.cli", argv)
        enable_huge_pages()
    args.command_line = f"{PROGRAM} " + shlex.join(_portable(argv))  # recorded by some commands
    try:
        return int(args.run(args))
    except USER_ERRORS as error:
        print(f"{PROGRAM} {args.command}: error: {_one_line(error)}", file=sys.stderr)
        if isinstance(error, CliError) and error.example:  # e.g. code that does the job
            print(error.example.rstrip("\n"), file=sys.stderr)
        return 2
    except Stopped as stopped:
        print(f"{PROGRAM} {args.command}: {stopped}", file=sys.stderr)
        return 128 + stopped.signal
    except KeyboardInterrupt:
        print(f"{PROGRAM} {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception:
        traceback.print_exc()
        print(
            f"{PROGRAM} {args.command}: this is a bug in lidar-nav-envs, not a problem with "
            "your input; please report it with the command line and the traceback above",
            file=sys.stderr,
        )
        return 1
