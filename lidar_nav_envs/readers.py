"""Readers for recorded real 2D-lidar scans: CARMEN logs, g2o graphs with scans, ROS bags.

Every reader returns one :class:`RecordedScans`: ranges in metres with the project's
no-return convention (:data:`~lidar_nav_envs.sensor.INVALID_RANGE`, ``0.0``), beam angles in
the sensor frame, and, where the log has them, the sensor's world-frame poses and the scan
timestamps.

Formats and the conventions chosen for them
-------------------------------------------
CARMEN logs (:func:`read_carmen`; plain text or gzip, told apart by the magic bytes)
    ``FLASER n r1..rn x y theta odom_x odom_y odom_theta timestamp host logger_timestamp``:
    ``x y theta`` is the (corrected) laser pose, used as the pose; ``timestamp`` is the time.
    FLASER carries no beam geometry: the beams cover the front half-plane counter-clockwise
    from the right, beam ``i`` at ``-90 deg + i * 180 deg / n`` (CARMEN's own ``fov = pi``,
    ``resolution = fov / n``), so the last beam is at ``90 - 180/n`` deg (89 deg for 180
    beams, 89.5 for 360). Projecting every scan of the Intel, Freiburg-079 and ACES logs with
    their corrected poses gives the sharpest map with this rule (fewest occupied 5 cm cells;
    ``180/(n-1)``, a centred fan or a fan ending at +90 deg are all blurrier), and Killian's
    ROBOTLASER1 lines state the same geometry. FLASER states no maximum range either: the
    ``max_range`` argument gives it, or by default the largest range in the file, which in
    these logs is the scanner's no-return code (81.83 m Intel, 81.91 m Freiburg, 50 m ACES).
    ``ROBOTLASER1 type start fov res maxrange accuracy remission_mode n r1..rn m e1..em
    laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv fsafety ssafety turnaxis
    timestamp host logger_timestamp``: beam ``i`` at ``start + i * res``, the laser pose is
    the pose, ``maxrange`` the maximum range. Other messages (ODOM, NEFF, PARAM, RLASER, ...)
    and ``#`` comments are ignored.
g2o pose graphs with scans (:func:`read_g2o`; ``.g2o`` text, gzip, or a zip holding one)
    Each ``VERTEX_SE2 id x y theta`` (an optimised robot pose) is paired with the
    ``ROBOTLASER1`` line that follows it. The pose reported is the vertex pose carried to the
    laser with the laser's offset from the robot stated in that ROBOTLASER1 line (in Killian
    the laser and robot poses there are equal, so the pose is the vertex pose). A vertex
    without a scan (the next VERTEX_SE2 or the end of the file comes first) is dropped: there
    is nothing to replay there. A ROBOTLASER1 without a vertex of its own has no optimised
    pose and is a malformed line. ``EDGE_SE2`` and every other line are ignored.
ROS bags (:func:`read_rosbag`; ROS1 ``.bag``, ROS2 bag folders, through ``rosbags``)
    ``sensor_msgs/LaserScan`` on one topic: beam ``i`` at ``angle_min + i * angle_increment``
    (a clockwise scan, ``angle_increment < 0``, is put into counter-clockwise order), the
    header stamp as the time, ``range_max`` as the maximum range, no poses.

The no-return rule, per format: a range is :data:`INVALID_RANGE` if it is not finite, not
positive, or -- CARMEN and g2o -- at or above the maximum range (Killian stores no return as
50.01..51.2 m with a 50 m maximum) or -- ROS -- outside ``[range_min, range_max]``.

Angles are in radians, counter-clockwise, 0 along the sensor's forward axis. CARMEN prints
angles in radians with 6 decimals; a ROBOTLASER1 start angle or resolution within 1e-4 deg of
a multiple of 1/8 deg is taken as that multiple (Killian: exactly -90 deg and 1 deg).

Malformed input raises :class:`ReaderError` naming the file and the 1-based line (or message)
number; with ``on_error="skip"`` such lines are skipped, counted in
:attr:`RecordedScans.skipped` and reported in one :class:`ReaderWarning`.
"""

from __future__ import annotations

import bz2
import gzip
import importlib.resources
import io
import math
import mmap
import os
import struct
import warnings
import zipfile
import zlib
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from lidar_nav_envs.sensor import INVALID_RANGE, LidarConfig

if TYPE_CHECKING:
    from collections.abc import Mapping

__all__ = [
    "KILLIAN_RESOURCE",
    "ReaderError",
    "ReaderWarning",
    "RecordedScans",
    "load_killian",
    "read_carmen",
    "read_g2o",
    "read_rosbag",
    "read_scans",
]

OnError = Literal["raise", "skip"]
PathLike = str | os.PathLike[str]

KILLIAN_RESOURCE = ("rtbdata", "data/killian.g2o.zip")
"""Package and path inside it of the default real dataset (MIT Killian Court, ``rtb-data``)."""

_GZIP_MAGIC = b"\x1f\x8b"
_ZIP_MAGICS = (b"PK\x03\x04", b"PK\x05\x06")
_ROS1_MAGIC = b"#ROSBAG V2.0\n"
_CARMEN_MESSAGES = ("FLASER", "ROBOTLASER1")
_TWO_PI = 2.0 * math.pi


class ReaderError(ValueError):
    """A recording that cannot be read: malformed, truncated, empty, or of the wrong kind."""


class ReaderWarning(UserWarning):
    """Lines or messages were skipped (``on_error="skip"``)."""


@dataclass(frozen=True, eq=False)
class RecordedScans:
    """Recorded 2D-lidar scans of one sensor, in the project's conventions.

    Attributes:
        ranges: float32 ``(N, B)``, metres; :data:`INVALID_RANGE` (``0.0``) where a beam has no
            valid return (see the module docstring for each format's rule).
        angles: float64 ``(B,)``, the beam angles in the sensor frame (radians,
            counter-clockwise, 0 = forward), strictly increasing and evenly spaced.
        max_range: the sensor's maximum range (metres); every valid range is at most this.
        poses: float64 ``(N, 3)``, the sensor's world-frame pose ``(x, y, yaw)`` (metres,
            radians; yaw as in the log, not wrapped) at each scan, or ``None`` (ROS bags).
        timestamps: float64 ``(N,)``, seconds (the clock of the log), or ``None``.
        source: name of the file the scans came from.
        skipped: number of malformed lines or messages skipped (``on_error="skip"``).

    The arrays are read-only (copies, unless given as read-only arrays of the right dtype).
    """

    ranges: npt.NDArray[np.float32]
    angles: npt.NDArray[np.float64]
    max_range: float
    poses: npt.NDArray[np.float64] | None = None
    timestamps: npt.NDArray[np.float64] | None = None
    source: str = ""
    skipped: int = 0

    def __post_init__(self) -> None:
        ranges = _readonly(self.ranges, np.float32)
        angles = _readonly(self.angles, np.float64)
        if ranges.ndim != 2:
            raise ValueError(f"ranges must have shape (N, B), got {ranges.shape}")
        if angles.shape != (ranges.shape[1],):
            raise ValueError(f"angles must have shape ({ranges.shape[1]},), got {angles.shape}")
        if not np.all(np.isfinite(angles)) or np.any(np.diff(angles) <= 0.0):
            raise ValueError("angles must be finite and strictly increasing")
        max_range = float(self.max_range)
        if not (math.isfinite(max_range) and max_range > 0.0):
            raise ValueError(f"max_range must be finite and positive, got {self.max_range!r}")
        if not np.all(np.isfinite(ranges)) or np.any(ranges < 0.0) or np.any(ranges > max_range):
            raise ValueError(
                f"ranges must be finite and in [0, max_range={max_range:g}] "
                "(INVALID_RANGE = 0.0 for no return)"
            )
        object.__setattr__(self, "ranges", ranges)
        object.__setattr__(self, "angles", angles)
        object.__setattr__(self, "max_range", max_range)
        for name, shape in (("poses", (len(ranges), 3)), ("timestamps", (len(ranges),))):
            value = getattr(self, name)
            if value is None:
                continue
            array = _readonly(value, np.float64)
            if array.shape != shape or not np.all(np.isfinite(array)):
                raise ValueError(f"{name} must be finite with shape {shape}, got {array.shape}")
            object.__setattr__(self, name, array)
        if isinstance(self.skipped, bool) or not isinstance(self.skipped, int) or self.skipped < 0:
            raise ValueError(f"skipped must be a non-negative integer, got {self.skipped!r}")

    def __len__(self) -> int:
        return len(self.ranges)

    def __repr__(self) -> str:
        poses = "poses" if self.poses is not None else "no poses"
        return (
            f"RecordedScans({len(self)} scans x {self.num_beams} beams, "
            f"max_range={self.max_range:g} m, {poses}, source={self.source!r}, "
            f"skipped={self.skipped})"
        )

    @property
    def num_beams(self) -> int:
        return int(self.ranges.shape[1])

    @property
    def valid_fraction(self) -> float:
        """Fraction of all beams with a valid return."""
        return float(np.count_nonzero(self.ranges)) / max(self.ranges.size, 1)

    def lidar_config(self) -> LidarConfig:
        """The noiseless :class:`LidarConfig` whose ``beam_angles`` are :attr:`angles`.

        A fan not centred on the forward axis is expressed with ``mount_yaw_deg`` (the angle of
        the fan's centre); a fan whose ``B`` beams cover the full circle gets ``fov_deg=360``.
        ``min_range`` is 0: the recordings mark near misses themselves.
        """
        return _config_for(self.angles, self.max_range)

    def subset(self, indices: npt.ArrayLike) -> RecordedScans:
        """The scans at ``indices`` (an integer array, a slice-like sequence or a mask)."""
        index = np.asarray(indices)
        if index.size == 0:
            index = index.astype(np.intp)
        elif index.dtype != bool:
            index = index.astype(np.intp, casting="safe")
        return RecordedScans(
            ranges=self.ranges[index].reshape(-1, self.num_beams),
            angles=self.angles,
            max_range=self.max_range,
            poses=None if self.poses is None else self.poses[index].reshape(-1, 3),
            timestamps=None if self.timestamps is None else self.timestamps[index].reshape(-1),
            source=self.source,
            skipped=self.skipped,
        )

    def with_ranges(self, ranges: npt.ArrayLike) -> RecordedScans:
        """The same scans (angles, poses, times) with other ranges of the same shape."""
        ranges = np.asarray(ranges, dtype=np.float32)
        if ranges.shape != self.ranges.shape:
            raise ValueError(f"ranges must have shape {self.ranges.shape}, got {ranges.shape}")
        return RecordedScans(
            ranges=ranges,
            angles=self.angles,
            max_range=self.max_range,
            poses=self.poses,
            timestamps=self.timestamps,
            source=self.source,
            skipped=self.skipped,
        )

    def with_max_range(self, max_range: float) -> RecordedScans:
        """The scans as a sensor with a shorter ``max_range`` (metres) would report them:
        ranges at or above it become :data:`INVALID_RANGE`."""
        if not (math.isfinite(max_range) and 0.0 < max_range <= self.max_range):
            raise ValueError(f"max_range must be in (0, {self.max_range:g}], got {max_range!r}")
        ranges = np.where(self.ranges >= max_range, np.float32(INVALID_RANGE), self.ranges)
        return RecordedScans(
            ranges=ranges,
            angles=self.angles,
            max_range=max_range,
            poses=self.poses,
            timestamps=self.timestamps,
            source=self.source,
            skipped=self.skipped,
        )


def read_carmen(
    path: PathLike,
    *,
    max_range: float | None = None,
    messages: Sequence[str] = _CARMEN_MESSAGES,
    on_error: OnError = "raise",
) -> RecordedScans:
    """Read the laser scans of a CARMEN log (plain text or gzip, detected by magic bytes).

    Args:
        path: the log file.
        max_range: maximum range (metres) for FLASER lines, which do not state it; ranges at or
            above it are no return. Default: the ROBOTLASER1 ``maxrange`` if the file has
            ROBOTLASER1 lines, else the largest range in the file (the no-return code of the
            scanner; a log without any no-return beam would lose its longest returns).
        messages: which scan messages to read (``"FLASER"``, ``"ROBOTLASER1"``). A log holding
            both kinds for the same scans should be read with one of them.
        on_error: ``"raise"`` (default) or ``"skip"`` malformed lines.

    Poses are the laser poses stated in the messages (FLASER: the corrected pose ``x y
    theta`` after the ranges); timestamps the messages' ``timestamp`` field (seconds).
    Raises :class:`ReaderError` for malformed lines, scans of different geometry in one file,
    a truncated gzip, or a file without scans.
    """
    path = Path(path)
    _check_on_error(on_error)
    kinds = tuple(messages)
    unknown = sorted(set(kinds) - set(_CARMEN_MESSAGES))
    if not kinds or unknown:
        raise ValueError(f"messages must be a non-empty subset of {_CARMEN_MESSAGES}, got {kinds}")
    if max_range is not None and not (math.isfinite(max_range) and max_range > 0.0):
        raise ValueError(f"max_range must be finite and positive, got {max_range!r}")
    builder = _ScanBuilder(path, on_error)
    with _text_lines(path, allow_zip=False) as lines:
        for lineno, line in lines:
            tokens = line.split()
            if not tokens or tokens[0] not in kinds:
                continue
            builder.parse(lineno, tokens, _parse_flaser if tokens[0] == "FLASER" else _parse_rl1)
    return builder.finish(max_range, what=" or ".join(kinds))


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
    _check_on_error(on_error)
    builder = _ScanBuilder(path, on_error)
    # The pending vertex: its pose, or the line number of a malformed one, or None.
    vertex: np.ndarray | int | None = None
    with _text_lines(path, allow_zip=True) as lines:
        for lineno, line in lines:
            tokens = line.split()
            if not tokens:
                continue
            if tokens[0] == "VERTEX_SE2":
                try:
                    vertex = _parse_vertex(tokens)
                except _LineError as error:
                    vertex = lineno
                    builder.bad_line(lineno, str(error))
            elif tokens[0] == "ROBOTLASER1":
                if isinstance(vertex, int):  # its vertex was malformed: skipped with it
                    builder.bad_line(
                        lineno, f"ROBOTLASER1 of the malformed vertex at line {vertex}"
                    )
                else:
                    builder.parse(lineno, tokens, _g2o_scan_parser(vertex))
                vertex = None
    return builder.finish(None, what="VERTEX_SE2 + ROBOTLASER1")


def read_rosbag(
    path: PathLike, topic: str = "/scan", *, on_error: OnError = "raise"
) -> RecordedScans:
    """Read ``sensor_msgs/LaserScan`` messages of one topic from a ROS1 or ROS2 bag.

    Args:
        path: a ROS1 ``.bag`` file or a ROS2 bag folder (``metadata.yaml`` + storage files).
        topic: the LaserScan topic.
        on_error: ``"raise"`` (default) or ``"skip"`` messages that cannot be decoded or have
            no usable geometry (no beams, a zero or non-finite increment, ``range_max <= 0``).

    Beam angles come from ``angle_min`` and ``angle_increment`` (float32 in the message),
    ``max_range`` from ``range_max``; ranges outside ``[range_min, range_max]`` or not finite
    are :data:`INVALID_RANGE`. Timestamps are the header stamps (seconds); there are no poses.

    ``rosbags`` (0.11) rejects ROS1 bags written by early rosbag versions whose index records
    state a wrong length (such as the CCNY laser_scan_matcher demo bag of 2010). For a ROS1
    bag that it rejects, the chunks are walked here without the index and the messages are
    decoded with ``rosbags``' ROS1 deserializer. Bags neither can read, a missing topic (the
    error lists the topics present), a topic of another type, and messages of different
    geometry raise :class:`ReaderError`.
    """
    path = Path(path)
    _check_on_error(on_error)
    if not path.exists():
        raise FileNotFoundError(f"no such ROS bag: {path}")
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as error:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            "reading ROS bags needs the rosbags package: pip install rosbags"
        ) from error
    builder = _ScanBuilder(path, on_error, unit="message")
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.LATEST)) as reader:
            _check_topic(path, topic, {conn.topic: conn.msgtype for conn in reader.connections})
            connections = [conn for conn in reader.connections if conn.topic == topic]
            parser = _laser_scan_parser(reader.deserialize)
            for number, (conn, _, raw) in enumerate(reader.messages(connections), start=1):
                builder.parse(number, (raw, conn.msgtype), parser)
    except ReaderError:
        raise
    except Exception as error:  # rosbags raises assorted errors (even AssertionError)
        if not (path.is_file() and _starts_with(path, _ROS1_MAGIC)):
            raise ReaderError(
                f"{path}: rosbags cannot read this bag ({_describe(error)})"
            ) from error
        builder = _ScanBuilder(path, on_error, unit="message")
        try:
            _read_ros1_without_index(path, topic, builder)
        except _BagFormatError as fallback_error:
            raise ReaderError(
                f"{path}: rosbags cannot read this ROS1 bag ({_describe(error)}) "
                f"and reading its chunks without the index failed too: {fallback_error}"
            ) from error
    return builder.finish(None, what=f"LaserScan messages on {topic}")


def read_scans(path: PathLike, *, on_error: OnError = "raise", **options: Any) -> RecordedScans:
    """Read a recording of any supported format, told apart by its content (then its suffix).

    ROS bags (ROS1 magic, ``.bag``, a folder with ``metadata.yaml``) go to
    :func:`read_rosbag`; zip archives and text with ``VERTEX_SE2`` lines (or a ``.g2o``
    suffix) to :func:`read_g2o`; text with CARMEN messages (or ``.log``/``.clf``) to
    :func:`read_carmen`. ``options`` are passed on (``topic``, ``max_range``, ``messages``).
    """
    path = Path(path)
    reader = _detect_reader(path)
    return reader(path, on_error=on_error, **options)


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


# --------------------------------------------------------------------------------------------
# Parsing helpers


class _LineError(Exception):
    """A malformed line or message; the reader adds the file name and the line number."""


@dataclass
class _Scan:
    ranges: np.ndarray  # float64, raw values from the log
    angle_min: float
    increment: float
    max_range: float | None  # None: not stated (FLASER)
    pose: np.ndarray | None
    timestamp: float
    low: float = 0.0  # ranges below this are no return (ROS range_min)
    inclusive_max: bool = False  # ROS: range_max itself is valid


class _ScanBuilder:
    """Collects parsed scans, checks they share one geometry, and handles ``on_error``."""

    def __init__(self, path: Path, on_error: OnError, unit: str = "line") -> None:
        self.path = path
        self.on_error = on_error
        self.unit = unit
        self.scans: list[_Scan] = []
        self.first_number = 0
        self.skipped = 0
        self.first_skip = ""

    def parse(self, number: int, item: Any, parser: Callable[[Any], _Scan]) -> None:
        try:
            scan = parser(item)
        except _LineError as error:
            self.bad_line(number, str(error))
            return
        if self.scans:
            self._check_geometry(number, scan)
        else:
            self.first_number = number
        self.scans.append(scan)

    def bad_line(self, number: int, reason: str) -> None:
        if self.on_error == "raise":
            raise ReaderError(f"{self.path}: {self.unit} {number}: {reason}")
        if not self.skipped:
            self.first_skip = f"{self.unit} {number}: {reason}"
        self.skipped += 1

    def _check_geometry(self, number: int, scan: _Scan) -> None:
        first = self.scans[0]
        problem = ""
        if scan.ranges.size != first.ranges.size:
            problem = f"{scan.ranges.size} beams"
        elif not (
            math.isclose(scan.angle_min, first.angle_min, abs_tol=1e-9)
            and math.isclose(scan.increment, first.increment, abs_tol=1e-12)
        ):
            problem = f"beams from {scan.angle_min:.9g} rad in steps of {scan.increment:.9g}"
        elif scan.max_range is not None and first.max_range is not None:
            if not math.isclose(scan.max_range, first.max_range, rel_tol=1e-9):
                problem = f"max range {scan.max_range:g} m"
        if problem:
            stated = "not stated" if first.max_range is None else f"{first.max_range:g} m"
            raise ReaderError(
                f"{self.path}: {self.unit} {number}: scan has {problem}, unlike the first scan "
                f"({self.unit} {self.first_number}: {first.ranges.size} beams from "
                f"{first.angle_min:.9g} rad in steps of {first.increment:.9g}, max range "
                f"{stated}); one file must hold scans of one sensor"
            )

    def finish(self, max_range: float | None, *, what: str) -> RecordedScans:
        if not self.scans:
            detail = f" ({self.skipped} malformed {self.unit}s skipped)" if self.skipped else ""
            raise ReaderError(f"{self.path}: no {what} scans found{detail}")
        if self.skipped:
            warnings.warn(
                f"{self.path}: skipped {self.skipped} malformed {self.unit}(s); "
                f"the first: {self.first_skip}",
                ReaderWarning,
                stacklevel=3,
            )
        first = self.scans[0]
        raw = np.stack([scan.ranges for scan in self.scans])
        if max_range is None:
            stated = [scan.max_range for scan in self.scans if scan.max_range is not None]
            if stated:
                max_range = stated[0]
            else:
                finite = raw[np.isfinite(raw)]
                max_range = float(finite.max()) if finite.size else 0.0
                if not max_range > 0.0:
                    raise ReaderError(f"{self.path}: no positive range to take as max range")
        with np.errstate(invalid="ignore"):
            above = raw > max_range if first.inclusive_max else raw >= max_range
            invalid = ~np.isfinite(raw) | (raw <= 0.0) | (raw < first.low) | above
        ranges = np.where(invalid, INVALID_RANGE, raw).astype(np.float32)
        # float32 rounding must not lift a valid range above max_range.
        cap = np.float32(max_range)
        if cap > max_range:
            cap = np.nextafter(cap, np.float32(0.0))
        np.minimum(ranges, cap, out=ranges)
        angles = first.angle_min + first.increment * np.arange(first.ranges.size)
        poses = [scan.pose for scan in self.scans if scan.pose is not None]
        return RecordedScans(
            ranges=ranges,
            angles=angles,
            max_range=max_range,
            poses=np.stack(poses) if len(poses) == len(self.scans) else None,
            timestamps=np.array([scan.timestamp for scan in self.scans]),
            source=self.path.name,
            skipped=self.skipped,
        )


def _parse_int(token: str, what: str) -> int:
    try:
        return int(token)
    except ValueError:
        raise _LineError(f"{what} {token!r} is not an integer") from None


def _parse_floats(tokens: Sequence[str], what: str) -> np.ndarray:
    try:
        return np.array(tokens, dtype=np.float64)
    except ValueError:
        for token in tokens:
            try:
                float(token)
            except ValueError:
                raise _LineError(f"{what}: {token!r} is not a number") from None
        raise


def _finite(values: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise _LineError(f"{what} is not finite: {values.tolist()}")
    return values


def _beam_count(tokens: Sequence[str], index: int) -> int:
    if len(tokens) <= index:
        raise _LineError(f"{tokens[0]}: too few fields ({len(tokens)})")
    n = _parse_int(tokens[index], "beam count")
    if n < 1:
        raise _LineError(f"beam count {n} is not positive")
    return n


def _parse_flaser(tokens: Sequence[str]) -> _Scan:
    """``FLASER n r1..rn x y theta odom_x odom_y odom_theta timestamp host logger_ts``."""
    n = _beam_count(tokens, 1)
    if len(tokens) != n + 11:
        raise _LineError(
            f"FLASER with n={n} beams needs {n + 11} fields, got {len(tokens)} "
            f"(the beam count disagrees with the ranges, or fields are missing)"
        )
    ranges = _parse_floats(tokens[2 : 2 + n], "range")
    pose = _finite(_parse_floats(tokens[2 + n : 5 + n], "pose"), "pose")
    timestamp = _finite(_parse_floats(tokens[8 + n : 9 + n], "timestamp"), "timestamp")
    return _Scan(ranges, -math.pi / 2, math.pi / n, None, pose, float(timestamp[0]))


def _parse_rl1(tokens: Sequence[str]) -> _Scan:
    """A ROBOTLASER1 line as a scan with the laser pose (see :func:`_parse_rl1_with_robot`)."""
    scan, _ = _parse_rl1_with_robot(tokens)
    return scan


def _parse_rl1_with_robot(tokens: Sequence[str]) -> tuple[_Scan, np.ndarray]:
    """``ROBOTLASER1 type start fov res maxrange accuracy remission_mode n r1..rn m e1..em
    laser_pose(3) robot_pose(3) tv rv fsafety ssafety turnaxis timestamp host logger_ts``:
    the scan with the laser pose, and the robot pose of the line."""
    n = _beam_count(tokens, 8)
    if len(tokens) <= 9 + n:
        raise _LineError(f"ROBOTLASER1 with n={n} beams: too few fields ({len(tokens)})")
    try:
        m = int(tokens[9 + n])
    except ValueError:
        m = -1
    if m < 0:
        raise _LineError(
            f"ROBOTLASER1 with n={n} beams: the remission count after the ranges, "
            f"{tokens[9 + n]!r}, is not a non-negative integer (the beam count disagrees with "
            "the ranges, or fields are missing)"
        )
    if len(tokens) != n + m + 24:
        raise _LineError(
            f"ROBOTLASER1 with n={n} beams and {m} remissions needs {n + m + 24} fields, got "
            f"{len(tokens)} (the beam count disagrees with the ranges, or fields are missing)"
        )
    start, fov, res, max_range = _finite(_parse_floats(tokens[2:6], "geometry"), "geometry")
    del fov  # the beams are start + i * res; fov is (n - 1) * res or n * res by convention
    if not res > 0.0:
        raise _LineError(f"angular resolution {res!r} is not positive")
    if not max_range > 0.0:
        raise _LineError(f"max range {max_range!r} is not positive")
    ranges = _parse_floats(tokens[9 : 9 + n], "range")
    poses = _finite(_parse_floats(tokens[10 + n + m : 16 + n + m], "pose"), "pose")
    timestamp = _finite(_parse_floats(tokens[21 + n + m : 22 + n + m], "timestamp"), "timestamp")
    scan = _Scan(
        ranges, _snap_angle(start), _snap_angle(res), max_range, poses[:3], float(timestamp[0])
    )
    return scan, poses[3:]


def _parse_vertex(tokens: Sequence[str]) -> np.ndarray:
    if len(tokens) != 5:
        raise _LineError(f"VERTEX_SE2 needs 5 fields (VERTEX_SE2 id x y theta), got {len(tokens)}")
    _parse_int(tokens[1], "vertex id")
    return _finite(_parse_floats(tokens[2:5], "vertex pose"), "vertex pose")


def _g2o_scan_parser(vertex: np.ndarray | None) -> Callable[[Sequence[str]], _Scan]:
    def parse(tokens: Sequence[str]) -> _Scan:
        if vertex is None:
            raise _LineError("ROBOTLASER1 without a VERTEX_SE2 of its own before it")
        scan, robot = _parse_rl1_with_robot(tokens)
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


def _snap_angle(radians: float) -> float:
    """An angle printed with 6 decimals, snapped to a multiple of 1/8 deg within 1e-4 deg."""
    degrees = math.degrees(radians)
    nice = round(degrees * 8.0) / 8.0
    return math.radians(nice) if abs(degrees - nice) < 1e-4 else radians


def _laser_scan_parser(deserialize: Callable[[bytes, str], Any]) -> Callable[[Any], _Scan]:
    def parse(item: tuple[bytes, str]) -> _Scan:
        raw, msgtype = item
        try:
            msg = deserialize(raw, msgtype)
            ranges = np.asarray(msg.ranges, dtype=np.float64).reshape(-1)
            angle_min = float(msg.angle_min)
            increment = float(msg.angle_increment)
            range_min, range_max = float(msg.range_min), float(msg.range_max)
            stamp = float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)
        except Exception as error:  # a message that does not decode
            raise _LineError(f"cannot decode ({_describe(error)})") from None
        if ranges.size == 0:
            raise _LineError("LaserScan has no ranges")
        if not (math.isfinite(angle_min) and math.isfinite(increment) and increment != 0.0):
            raise _LineError(f"bad beam geometry: angle_min={angle_min}, increment={increment}")
        if not (math.isfinite(range_max) and range_max > 0.0 and math.isfinite(range_min)):
            raise _LineError(f"bad range limits: [{range_min}, {range_max}]")
        if increment < 0.0:  # clockwise: reverse into counter-clockwise order
            angle_min += increment * (ranges.size - 1)
            increment = -increment
            ranges = ranges[::-1]
        return _Scan(ranges, angle_min, increment, range_max, None, stamp, range_min, True)

    return parse


def _check_topic(path: Path, topic: str, found: Mapping[str, str]) -> str:
    if topic not in found:
        listing = ", ".join(f"{name} ({kind})" for name, kind in sorted(found.items()))
        raise ReaderError(f"{path}: no topic {topic!r}; topics present: {listing or 'none'}")
    msgtype = found[topic]
    if msgtype.replace("/msg/", "/") != "sensor_msgs/LaserScan":
        raise ReaderError(f"{path}: topic {topic!r} has type {msgtype}, not sensor_msgs/LaserScan")
    return msgtype


def _config_for(angles: np.ndarray, max_range: float) -> LidarConfig:
    n = angles.size
    if n < 2:
        raise ValueError("a LidarConfig needs at least 2 beams")
    increment = (angles[-1] - angles[0]) / (n - 1)
    if not np.allclose(np.diff(angles), increment, rtol=0.0, atol=1e-9):
        raise ValueError("the beam angles are not evenly spaced")
    if abs(increment * n - _TWO_PI) < 1e-9:
        fov_deg = 360.0
        centre = angles[0] + math.pi
    else:
        fov_deg = math.degrees(angles[-1] - angles[0])
        centre = (angles[0] + angles[-1]) / 2
    if fov_deg > 360.0:
        raise ValueError(f"the beams span {fov_deg:g} deg, more than a full circle")
    return LidarConfig(
        num_beams=n,
        fov_deg=fov_deg,
        max_range=max_range,
        min_range=0.0,
        mount_yaw_deg=math.degrees(centre),
        range_noise_std=0.0,
        dropout_probability=0.0,
    )


def _readonly(value: Any, dtype: type[np.generic]) -> np.ndarray:
    """A read-only array: ``value`` itself if it already is one of ``dtype``, else a copy."""
    if isinstance(value, np.ndarray) and value.dtype == dtype and not value.flags.writeable:
        return value
    array = np.array(value, dtype=dtype, copy=True)
    array.setflags(write=False)
    return array


def _describe(error: BaseException) -> str:
    text = str(error)
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _check_on_error(on_error: str) -> None:
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error must be 'raise' or 'skip', got {on_error!r}")


# --------------------------------------------------------------------------------------------
# Files


def _starts_with(path: Path, magic: bytes) -> bool:
    with path.open("rb") as handle:
        return handle.read(len(magic)) == magic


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


@contextmanager
def _text_lines(path: Path, *, allow_zip: bool) -> Iterator[Iterator[tuple[int, str]]]:
    """Numbered lines (from 1) of a text file, gzip or (``allow_zip``) zip archive.

    Decompression errors (a truncated gzip, a bad CRC) become :class:`ReaderError`.
    """
    with path.open("rb") as raw:
        magic = raw.read(4)
        raw.seek(0)
        if not magic:
            raise ReaderError(f"{path}: empty file")
        with ExitStack() as stack:
            binary: IO[bytes]
            if magic.startswith(_GZIP_MAGIC):
                binary = stack.enter_context(gzip.GzipFile(fileobj=raw, mode="rb"))
            elif magic in _ZIP_MAGICS:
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


def _detect_reader(path: Path) -> Callable[..., RecordedScans]:
    if not path.exists():
        raise FileNotFoundError(f"no such file or folder: {path}")
    if path.is_dir():
        if (path / "metadata.yaml").exists():
            return read_rosbag
        raise ReaderError(f"{path}: a folder, but not a ROS2 bag (no metadata.yaml)")
    with path.open("rb") as handle:
        head = handle.read(len(_ROS1_MAGIC))
    suffix = path.suffix.lower()
    if head == _ROS1_MAGIC or suffix in (".bag", ".db3", ".mcap"):
        return read_rosbag
    if head[:4] in _ZIP_MAGICS:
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
    raise ReaderError(f"{path}: cannot tell the format (not a ROS bag, g2o file or CARMEN log)")


def _first_keyword(path: Path, max_lines: int = 2000) -> str | None:
    """``"VERTEX_SE2"`` or ``"CARMEN"`` from the first lines, ``None`` if neither shows.

    The first known keyword decides: in a g2o file a VERTEX_SE2 precedes its ROBOTLASER1.
    """
    carmen = {"FLASER", "ROBOTLASER1", "ODOM", "PARAM", "RAWLASER1", "RLASER", "NEFF", "SYNC"}
    try:
        with _text_lines(path, allow_zip=False) as lines:
            for lineno, line in lines:
                word = line.split(maxsplit=1)[0] if line.strip() else ""
                if word in ("VERTEX_SE2", "EDGE_SE2"):
                    return "VERTEX_SE2"
                if word in carmen:
                    return "CARMEN"
                if lineno >= max_lines:
                    break
    except ReaderError:
        return None
    return None


# --------------------------------------------------------------------------------------------
# ROS1 bags without their index


class _BagFormatError(ReaderError):
    """The bytes of a ROS1 bag do not follow the format (the index-free walk gives up)."""


def _ros1_header(buf: Any, start: int, stop: int) -> dict[str, bytes]:
    fields: dict[str, bytes] = {}
    pos = start
    while pos < stop:
        if pos + 4 > stop:
            raise _BagFormatError(f"record header cut short at byte {pos}")
        (size,) = struct.unpack_from("<I", buf, pos)
        entry = bytes(buf[pos + 4 : pos + 4 + size])
        if pos + 4 + size > stop or b"=" not in entry:
            raise _BagFormatError(f"bad record header field at byte {pos}")
        name, _, value = entry.partition(b"=")
        fields[name.decode("ascii", "replace")] = value
        pos += 4 + size
    return fields


def _u32(header: Mapping[str, bytes], name: str) -> int:
    value = header.get(name, b"")
    if len(value) != 4:
        raise _BagFormatError(f"record header field {name!r} missing or not 4 bytes")
    return int(struct.unpack("<I", value)[0])


def _ros1_records(buf: Any, start: int, stop: int) -> Iterator[tuple[dict[str, bytes], int, int]]:
    """``(header, data_start, data_stop)`` of the records in ``buf[start:stop]``."""
    pos = start
    while pos < stop:
        if pos + 4 > stop:
            raise _BagFormatError(f"record cut short at byte {pos}")
        (header_size,) = struct.unpack_from("<I", buf, pos)
        header_stop = pos + 4 + header_size
        if header_stop + 4 > stop:
            raise _BagFormatError(f"record header at byte {pos} runs past the end")
        header = _ros1_header(buf, pos + 4, header_stop)
        (data_size,) = struct.unpack_from("<I", buf, header_stop)
        if header.get("op") == b"\x04" and _u32(header, "ver") == 1:
            # Index data v1 holds count * 12 bytes; early rosbag wrote a wrong data length.
            data_size = 12 * _u32(header, "count")
        data_start = header_stop + 4
        if data_start + data_size > stop:
            raise _BagFormatError(f"record data at byte {data_start} runs past the end")
        yield header, data_start, data_start + data_size
        pos = data_start + data_size


def _read_ros1_without_index(path: Path, topic: str, builder: _ScanBuilder) -> None:
    """Walk the chunks of a ROS1 v2.0 bag in file order and parse the ``topic`` messages."""
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC)
    laser_md5 = typestore.generate_msgdef("sensor_msgs/msg/LaserScan")[1]
    topics: dict[int, tuple[str, str, str]] = {}
    messages: list[tuple[int, bytes]] = []
    with path.open("rb") as handle, mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        # The bag header record comes first; the index (connections, chunk infos) from
        # index_pos on is not needed: connection records are repeated inside the chunks.
        first = next(_ros1_records(buf, len(_ROS1_MAGIC), len(buf)), None)
        if first is None:
            raise _BagFormatError("nothing after the magic line")
        header, _, after_header = first
        if header.get("op") != b"\x03" or len(header.get("index_pos", b"")) != 8:
            raise _BagFormatError("no bag header record after the magic line")
        (index_pos,) = struct.unpack("<Q", header["index_pos"])
        stop = index_pos if after_header < index_pos <= len(buf) else len(buf)
        for header, data_start, data_stop in _ros1_records(buf, after_header, stop):
            if header.get("op") != b"\x05":
                continue
            chunk = _ros1_chunk(header, buf[data_start:data_stop])
            for inner, begin, end in _ros1_records(chunk, 0, len(chunk)):
                if inner.get("op") == b"\x07":
                    info = _ros1_header(chunk, begin, end)
                    topics[_u32(inner, "conn")] = (
                        inner.get("topic", b"").decode("utf-8", "replace"),
                        info.get("type", b"").decode("utf-8", "replace"),
                        info.get("md5sum", b"").decode("ascii", "replace"),
                    )
                elif inner.get("op") == b"\x02":
                    messages.append((_u32(inner, "conn"), chunk[begin:end]))
    found = {name: kind for name, kind, _ in topics.values()}
    _check_topic(path, topic, found)
    wanted = {conn for conn, (name, _, md5) in topics.items() if name == topic}
    for conn in wanted:
        if topics[conn][2] != laser_md5:
            raise ReaderError(
                f"{path}: topic {topic!r} has a LaserScan definition with md5 {topics[conn][2]}, "
                f"not the standard {laser_md5}"
            )
    parser = _laser_scan_parser(typestore.deserialize_ros1)
    number = 0
    for conn, raw in messages:
        if conn in wanted:
            number += 1
            builder.parse(number, (raw, "sensor_msgs/msg/LaserScan"), parser)


def _ros1_chunk(header: Mapping[str, bytes], data: bytes) -> bytes:
    compression = header.get("compression", b"none").decode("ascii", "replace")
    if compression == "none":
        return bytes(data)
    if compression == "bz2":
        try:
            return bz2.decompress(data)
        except (OSError, ValueError) as error:
            raise _BagFormatError(f"bad bz2 chunk ({error})") from error
    if compression == "lz4":
        try:
            import lz4.frame  # type: ignore[import-not-found]
        except ImportError as error:
            raise _BagFormatError("an lz4 chunk, and the lz4 package is not installed") from error
        return bytes(lz4.frame.decompress(data))
    raise _BagFormatError(f"unknown chunk compression {compression!r}")
