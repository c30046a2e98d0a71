"""g2o pose graphs with scans (``.g2o`` text, gzip, or a zip holding one), and Killian Court.

Each ``VERTEX_SE2 id x y theta`` (an optimised robot pose) is paired with the ``ROBOTLASER1``
line that follows it (parsed as in :mod:`lidar_nav_envs.readers.carmen`). The pose reported is
the vertex pose carried to the laser with the laser's offset from the robot stated in that
ROBOTLASER1 line (in Killian the laser and robot poses there are equal, so the pose is the
vertex pose). A vertex without a scan (the next VERTEX_SE2 or the end of the file comes first)
is dropped: there is nothing to replay there. A ROBOTLASER1 without a vertex of its own has no
optimised pose and is a malformed line. ``EDGE_SE2`` and every other record (a line starting
with an upper-case tag), comments and blank lines are not read, only counted by kind in
:attr:`RecordedScans.report`, as the dropped vertices are; any other line is malformed.
"""

from __future__ import annotations

import importlib.resources
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from lidar_nav_envs.readers import _scans
from lidar_nav_envs.readers._files import text_lines
from lidar_nav_envs.readers._scans import LineError, Scan, ScanBuilder, other_line_kind
from lidar_nav_envs.readers.carmen import parse_rl1_with_robot
from lidar_nav_envs.readers.recording import OnError, PathLike, RecordedScans

KILLIAN_RESOURCE = ("rtbdata", "data/killian.g2o.zip")
"""Package and path inside it of the default real dataset (MIT Killian Court, ``rtb-data``)."""


def read_g2o(path: PathLike, *, on_error: OnError = "raise") -> RecordedScans:
    """Read the scans of a g2o graph that pairs ``VERTEX_SE2`` poses with ``ROBOTLASER1`` scans.

    Args:
        path: a ``.g2o`` text file, gzipped or not, or a zip archive holding one ``.g2o`` file
            (macOS ``__MACOSX/`` entries are ignored).
        on_error: ``"raise"`` (default) or ``"skip"`` malformed lines.

    Each vertex is paired with the ROBOTLASER1 line after it; the pose is the vertex's
    (optimised) pose carried to the laser by that line's laser-to-robot offset. See the module
    docstring for vertices without scans and scans without vertices.
    """
    path = Path(path)
    builder = ScanBuilder(path, on_error)
    # The pending vertex: its line number and pose (None where the vertex was malformed).
    vertex: tuple[int, np.ndarray | None] | None = None
    with text_lines(path, allow_zip=True, what="g2o file") as lines:
        for lineno, line in lines:
            tokens = line.split()
            if tokens and tokens[0] == "VERTEX_SE2":
                if vertex is not None and vertex[1] is not None:
                    builder.other_line(vertex[0], "VERTEX_SE2 lines without a scan")
                try:
                    vertex = (lineno, _parse_vertex(tokens))
                except LineError as error:
                    vertex = (lineno, None)
                    builder.bad_line(lineno, str(error), kind="malformed VERTEX_SE2 lines")
            elif tokens and tokens[0] == "ROBOTLASER1":
                if vertex is not None and vertex[1] is None:  # skipped with its vertex
                    builder.bad_line(
                        lineno,
                        f"ROBOTLASER1 of the malformed vertex at line {vertex[0]}",
                        kind="ROBOTLASER1 lines of malformed vertices",
                    )
                else:
                    pose = None if vertex is None else vertex[1]
                    builder.parse(
                        lineno, tokens, _scan_parser(pose), kind="malformed ROBOTLASER1 lines"
                    )
                vertex = None
            elif (kind := other_line_kind(tokens)) is not None:
                builder.other_line(lineno, kind)
            else:
                builder.bad_line(
                    lineno,
                    f"not a g2o record: starts with {tokens[0][:20]!r}, not with a tag such as "
                    "VERTEX_SE2 or EDGE_SE2",
                    kind="lines that are not g2o records",
                )
    if vertex is not None and vertex[1] is not None:
        builder.other_line(vertex[0], "VERTEX_SE2 lines without a scan")
    return builder.finish(None, what="VERTEX_SE2 + ROBOTLASER1")


def load_killian(*, on_error: OnError = "raise") -> RecordedScans:
    """MIT Killian Court (3873 scans of 180 beams, 50 m maximum range, optimised poses).

    Read from ``rtbdata/data/killian.g2o.zip`` of the installed ``rtb-data`` package (never
    downloaded). Raises ``gymnasium.error.DependencyNotInstalled`` without that package.
    """
    package, resource = KILLIAN_RESOURCE
    try:
        root = importlib.resources.files(package)
    except ImportError as error:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            "the Killian Court dataset ships in the rtb-data package: "
            "pip install 'lidar-nav-envs[real]'"
        ) from error
    entry = root.joinpath(*resource.split("/"))
    if not entry.is_file():
        raise FileNotFoundError(f"the installed {package} package has no {resource}")
    with importlib.resources.as_file(entry) as file:
        return read_g2o(file, on_error=on_error)


def _parse_vertex(tokens: Sequence[str]) -> np.ndarray:
    if len(tokens) != 5:
        raise LineError(f"VERTEX_SE2 needs 5 fields (VERTEX_SE2 id x y theta), got {len(tokens)}")
    _scans.parse_int(tokens[1], "vertex id")
    return _scans.finite(_scans.parse_floats(tokens[2:5], "vertex pose"), "vertex pose")


def _scan_parser(vertex: np.ndarray | None) -> Callable[[Sequence[str]], Scan]:
    def parse(tokens: Sequence[str]) -> Scan:
        if vertex is None:
            raise LineError("ROBOTLASER1 without a VERTEX_SE2 of its own before it")
        scan, robot = parse_rl1_with_robot(tokens)
        assert scan.pose is not None
        scan.pose = _carry_to_laser(vertex, robot, scan.pose)
        return scan

    return parse


def _carry_to_laser(vertex: np.ndarray, robot: np.ndarray, laser: np.ndarray) -> np.ndarray:
    """The vertex pose moved by the laser's offset from the robot (both as logged)."""
    if np.array_equal(robot, laser):
        return vertex.copy()
    c, s = math.cos(robot[2]), math.sin(robot[2])
    dx, dy = laser[0] - robot[0], laser[1] - robot[1]
    local = (c * dx + s * dy, -s * dx + c * dy)
    c, s = math.cos(vertex[2]), math.sin(vertex[2])
    return np.array(
        [
            vertex[0] + c * local[0] - s * local[1],
            vertex[1] + s * local[0] + c * local[1],
            vertex[2] + (laser[2] - robot[2]),
        ]
    )
