"""What several ``lidar-nav`` commands share: the user error they raise, argument types that
make a bad value a one-line usage error, the flags more than one family adds, and torch's
threads. A type or a flag that one family alone uses lives with that family's commands."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path


class CliError(Exception):
    """A user error a command found: printed as one line, exit code 2.

    ``example``: lines printed after that line as they are (e.g. code that does what the
    command could not), or ``""``."""

    def __init__(self, message: str, *, example: str = "") -> None:
        super().__init__(message)
        self.example = example


# -- argument types: a bad value is a one-line usage error ------------------------------------


def _integer(low: int) -> Callable[[str], int]:
    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {text!r}")
        return value

    convert.__name__ = f"integer >= {low}"
    return convert


def _number(low: float, *, inclusive: bool) -> Callable[[str], float]:
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (value >= low if inclusive else value > low) or value == float("inf"):
            bound = f">= {low:g}" if inclusive else f"> {low:g}"
            raise argparse.ArgumentTypeError(f"expected a finite number {bound}, got {text!r}")
        return value

    convert.__name__ = "number"
    return convert


POSITIVE = _integer(1)
NON_NEGATIVE = _integer(0)
POSITIVE_NUMBER = _number(0.0, inclusive=False)
NON_NEGATIVE_NUMBER = _number(0.0, inclusive=True)


def renamed(flag: str, renames: dict[str, str]) -> Callable[[str], str]:
    """A type that refuses an old value of ``flag`` (one used before 0.1.0), naming the new one."""

    def convert(text: str) -> str:
        if text in renames:
            raise argparse.ArgumentTypeError(f"{text} is now called {renames[text]}; use that name")
        return text

    convert.__name__ = flag
    return convert


def precision(text: str) -> str:
    """``fp32`` or ``bf16`` (``auto``, which picked bf16 by the CPU, is refused in one line)."""
    from lidar_nav_envs._runtime import check_precision

    try:
        return check_precision(text, "precision")
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def bundled_name(text: str) -> str:
    """A bundled model's name (an old name is refused with the new one)."""
    from lidar_nav_envs.pretrained import RENAMED_MODELS, list_models

    if text in RENAMED_MODELS:
        raise argparse.ArgumentTypeError(f"{text} is now called {RENAMED_MODELS[text]}")
    if text not in list_models():
        raise argparse.ArgumentTypeError(
            f"unknown bundled model {text!r}; bundled: {', '.join(list_models())} "
            "('lidar-nav models' describes them)"
        )
    return text


def known_env_id(text: str) -> str:
    """A registered env id (``SimpleRoom-v0``, ...)."""
    from lidar_nav_envs.registration import ENV_IDS

    if text not in ENV_IDS:
        raise argparse.ArgumentTypeError(
            f"unknown env id {text!r}; choose one of {', '.join(ENV_IDS)}"
        )
    return text


def existing_folder(text: str) -> str:
    """An existing folder."""
    if not Path(text).is_dir():
        what = "is not a folder" if Path(text).exists() else "does not exist"
        raise argparse.ArgumentTypeError(f"{text} {what}")
    return text


# -- flags of several families ----------------------------------------------------------------


def add_ray_address(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--ray-address",
        metavar="ADDRESS",
        help=f"{what} ('auto': the cluster started on this machine with 'ray start'; "
        "default: on this machine, --workers processes)",
    )


def add_fast_cpu_option(parser: argparse.ArgumentParser) -> None:
    """``--no-fast-cpu`` for a command that runs torch: by default the ``lidar-nav`` process
    restarts itself once with jemalloc and asks torch for huge pages (``_runtime``; measured in
    ``speed/image_encoding.py`` and ``speed/vae_training_speed.py``); a call of
    :func:`lidar_nav_envs.cli.main` with its own ``argv`` never restarts its process."""
    parser.add_argument(
        "--no-fast-cpu",
        action="store_true",
        help="no jemalloc restart and no huge pages (default: both where available)",
    )
    parser.set_defaults(fast_cpu=True)


def set_torch_threads(threads: int | None) -> None:
    if threads:
        import torch

        torch.set_num_threads(threads)
