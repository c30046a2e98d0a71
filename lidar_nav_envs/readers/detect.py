"""Reading a recording of any supported format, told apart by its content (then its suffix)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from lidar_nav_envs.readers._files import ZIP_MAGICS, head, text_lines
from lidar_nav_envs.readers.carmen import read_carmen
from lidar_nav_envs.readers.g2o import read_g2o
from lidar_nav_envs.readers.recording import (
    FROM_ARRAYS_EXAMPLE,
    OnError,
    PathLike,
    ReaderError,
    RecordedScans,
    UnknownFormatError,
)
from lidar_nav_envs.readers.rosbag import OLD_BAG_MAGICS, read_rosbag

_OPTIONS: dict[Callable[..., RecordedScans], tuple[str, str]] = {
    read_carmen: ("a CARMEN log", "max_range, messages"),
    read_g2o: ("a g2o graph", ""),
    read_rosbag: ("a ROS bag", "topic"),
}
_CARMEN_WORDS = {"FLASER", "ROBOTLASER1", "ODOM", "PARAM", "RAWLASER1", "RLASER", "NEFF", "SYNC"}


def read_scans(path: PathLike, *, on_error: OnError = "raise", **options: Any) -> RecordedScans:
    """Read a recording of any supported format, told apart by its content (then its suffix).

    ROS bags (a ROS1 magic line, ``.bag``, a folder with ``metadata.yaml``) go to
    :func:`~lidar_nav_envs.readers.read_rosbag`; zip archives and text with ``VERTEX_SE2``
    lines (or a ``.g2o`` suffix) to :func:`~lidar_nav_envs.readers.read_g2o`; text with CARMEN
    messages (or ``.log``/``.clf``) to :func:`~lidar_nav_envs.readers.read_carmen`.
    ``options`` are passed on (``topic`` for bags; ``max_range``, ``messages`` for CARMEN
    logs); one that the file's reader does not take is a ``ValueError`` naming the format.
    """
    path = Path(path)
    reader = detect_reader(path)
    kind, accepted = _OPTIONS[reader]
    unknown = sorted(set(options) - set(accepted.replace(" ", "").split(",")))
    if unknown:
        raise ValueError(
            f"{path}: is {kind}; the option(s) {', '.join(unknown)} do not apply to it "
            f"(it takes {accepted or 'no options'})"
        )
    return reader(path, on_error=on_error, **options)


def detect_reader(path: Path) -> Callable[..., RecordedScans]:
    """The reader function for a file or folder (see :func:`read_scans`)."""
    if not path.exists():
        raise FileNotFoundError(f"no such file or folder: {path}")
    if path.is_dir():
        if (path / "metadata.yaml").exists():
            return read_rosbag
        raise ReaderError(f"{path}: a folder, but not a ROS2 bag (no metadata.yaml)")
    start = head(path, 16)
    suffix = path.suffix.lower()
    if start.startswith(OLD_BAG_MAGICS) or suffix in (".bag", ".db3", ".mcap"):
        return read_rosbag
    if start[:4] in ZIP_MAGICS:
        return read_g2o
    keyword = _first_keyword(path)
    if keyword == "VERTEX_SE2":
        return read_g2o
    if keyword == "CARMEN":
        return read_carmen
    names = [part.lower() for part in path.suffixes]
    if ".g2o" in names:
        return read_g2o
    if ".log" in names or ".clf" in names:
        return read_carmen
    raise UnknownFormatError(
        f"{path}: cannot tell the format (not a ROS bag, g2o file or CARMEN log); a format of "
        "your own needs no reader: build a RecordedScans from its arrays (angles in radians in "
        "the sensor frame, poses (N, 3) as x, y in metres and yaw in radians), e.g.:\n"
        + FROM_ARRAYS_EXAMPLE
    )


def _first_keyword(path: Path, max_lines: int = 2000) -> str | None:
    """``"VERTEX_SE2"`` or ``"CARMEN"`` from the first lines, ``None`` if neither shows.

    The first known keyword decides: in a g2o file a VERTEX_SE2 precedes its ROBOTLASER1.
    """
    try:
        with text_lines(path, allow_zip=False, what="recording") as lines:
            for lineno, line in lines:
                word = line.split(maxsplit=1)[0] if line.strip() else ""
                if word in ("VERTEX_SE2", "EDGE_SE2"):
                    return "VERTEX_SE2"
                if word in _CARMEN_WORDS:
                    return "CARMEN"
                if lineno >= max_lines:
                    break
    except ReaderError:
        return None
    return None
