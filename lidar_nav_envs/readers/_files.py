"""Opening recordings: magic bytes, numbered text lines of plain, gzip or zip files."""

from __future__ import annotations

import gzip
import io
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import IO

from lidar_nav_envs.readers.recording import ReaderError

GZIP_MAGIC = b"\x1f\x8b"
ZIP_MAGICS = (b"PK\x03\x04", b"PK\x05\x06")


def head(path: Path, size: int) -> bytes:
    """The first ``size`` bytes of a file."""
    with path.open("rb") as handle:
        return handle.read(size)


def _zip_member(archive: zipfile.ZipFile, path: Path) -> str:
    names = [
        info.filename
        for info in archive.infolist()
        if not info.is_dir()
        and not info.filename.startswith("__MACOSX/")
        and not Path(info.filename).name.startswith("._")
    ]
    g2o = [name for name in names if name.lower().endswith(".g2o")]
    if len(g2o) == 1:
        return g2o[0]
    if not g2o and len(names) == 1:
        return names[0]
    raise ReaderError(f"{path}: expected one .g2o file in the zip archive, found {names}")


def check_file(path: Path, what: str) -> None:
    """Refuse a missing path (``FileNotFoundError``) or a folder (:class:`ReaderError`) where a
    file, ``what`` (``"CARMEN log"``), is expected."""
    if not path.exists():
        raise FileNotFoundError(f"no such {what}: {path}")
    if path.is_dir():
        raise ReaderError(f"{path}: is a folder, not a {what} file")


@contextmanager
def text_lines(path: Path, *, allow_zip: bool, what: str) -> Iterator[Iterator[tuple[int, str]]]:
    """Numbered lines (from 1) of a text file, gzip or (``allow_zip``) zip archive.

    ``what`` names the file's kind where it is missing or a folder (:func:`check_file`).
    Decompression errors (a truncated gzip, a bad CRC) become :class:`ReaderError`.
    """
    check_file(path, what)
    with path.open("rb") as raw:
        magic = raw.read(4)
        raw.seek(0)
        if not magic:
            raise ReaderError(f"{path}: empty file")
        with ExitStack() as stack:
            binary: IO[bytes]
            if magic.startswith(GZIP_MAGIC):
                binary = stack.enter_context(gzip.GzipFile(fileobj=raw, mode="rb"))
            elif magic in ZIP_MAGICS:
                if not allow_zip:
                    raise ReaderError(f"{path}: is a zip archive, expected a text or gzip file")
                try:
                    archive = stack.enter_context(zipfile.ZipFile(raw))
                    binary = stack.enter_context(archive.open(_zip_member(archive, path)))
                except (zipfile.BadZipFile, OSError) as error:
                    raise ReaderError(f"{path}: bad zip archive ({error})") from error
            else:
                binary = raw
            text = io.TextIOWrapper(binary, encoding="utf-8", errors="replace")
            yield _numbered(text, path)


def _numbered(text: IO[str], path: Path) -> Iterator[tuple[int, str]]:
    try:
        yield from enumerate(text, start=1)
    except (EOFError, OSError, zlib.error, zipfile.BadZipFile) as error:
        raise ReaderError(f"{path}: truncated or corrupt file ({error})") from error
