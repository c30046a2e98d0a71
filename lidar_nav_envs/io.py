"""Atomic file writing: readers never see half-written files; a failed write keeps the old one."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import stat
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; on success it replaces ``path`` in one step.

    On any error the temporary file is removed and an existing ``path`` is left untouched. The
    file gets the permissions an ordinary ``open`` would give it (``0o666`` less the umask), or
    keeps those of the file it replaces (the temporary file itself starts as ``0o600``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    permissions = _permissions_for(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, permissions)
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise


def _current_umask() -> int:
    """The process's umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _permissions_for(path: Path) -> int:
    """Mode bits for a file written at ``path``: those of the file there, else the umask's."""
    try:
        return stat.S_IMODE(path.stat().st_mode)
    except FileNotFoundError:
        return 0o666 & ~_current_umask()


def write_text(path: str | os.PathLike, text: str) -> Path:
    with atomic_write(path, "w") as handle:
        handle.write(text)
    return Path(path)


def write_json(path: str | os.PathLike, data: Any) -> Path:
    return write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def write_gif(
    path: str | os.PathLike,
    frames: Sequence[np.ndarray],
    fps: float = 5.0,
    *,
    repeats: Sequence[int] | None = None,
) -> Path:
    """Write RGB frames ``(H, W, 3)`` uint8 as an animated GIF (needs Pillow: ``[plot]``).

    Each frame shows ``1 / fps`` seconds, times its entry of ``repeats`` where given."""
    try:
        from PIL import Image
    except ImportError as error:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            "writing GIFs needs Pillow: pip install 'lidar-nav-envs[plot]'"
        ) from error
    if not frames:
        raise ValueError("write_gif needs at least one frame")
    images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
    buffer = io.BytesIO()
    images[0].save(
        buffer,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=[int(1000 * r / fps) for r in repeats or [1] * len(images)],
        loop=0,
    )
    with atomic_write(path) as handle:
        handle.write(buffer.getvalue())
    return Path(path)


def read_csv_rows(path: str | os.PathLike) -> list[dict[str, str]]:
    """The rows of a CSV file with a header, as dicts; ``[]`` if the file does not exist."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def write_csv_rows(path: str | os.PathLike, rows: Sequence[dict], columns: Sequence[str]) -> Path:
    """Write ``rows`` (dicts) under the header ``columns``, atomically."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns))
    writer.writeheader()
    writer.writerows(rows)
    return write_text(path, buffer.getvalue())
