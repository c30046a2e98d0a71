"""CARMEN logs (``.log``, ``.clf``; plain text or gzip): ``FLASER`` and ``ROBOTLASER1`` scans.

``FLASER n r1..rn x y theta odom_x odom_y odom_theta timestamp host logger_timestamp``
    ``x y theta`` is the (corrected) laser pose, used as the pose; ``timestamp`` is the time.
    FLASER states neither the beam geometry nor the maximum range:

    * Beam angles follow CARMEN's own rule for SICK scanners (``carmen_laser_guess_fov`` and
      ``carmen_laser_guess_angle_increment`` of its log reader), counter-clockwise from the
      first beam (see :func:`flaser_geometry`):

      ======== ============ ===================== =====================================
      beams    step         first .. last beam    note
      ======== ============ ===================== =====================================
      181      1 deg        -90 .. +90 deg        the full 180 degrees
      180      1 deg        -90 .. +89 deg        the 181st beam is dropped
      361      0.5 deg      -90 .. +90 deg        the full 180 degrees
      360      0.5 deg      -90 .. +89.5 deg      the 361st beam is dropped
      401      0.25 deg     -50 .. +50 deg        a 100 deg scanner, centred
      400      0.25 deg     -50 .. +49.75 deg     the 401st beam is dropped
      other n  180/(n-1)    -90 .. +90 deg        the full 180 degrees
      ======== ============ ===================== =====================================

      CARMEN starts every FLASER fan at -90 deg, also the 100 deg ones; a SICK scanner in its
      100 deg mode scans the middle of its half-plane, so those fans are centred here. The
      Intel and ACES logs (180 beams) and Freiburg 079 (360) give their sharpest maps with
      this rule (projecting every scan with its corrected pose; ``180/n`` or a centred fan
      are blurrier), and Killian's ROBOTLASER1 lines state the same geometry for 180 beams.
    * The maximum range is the ``max_range`` argument, or by default the lowest no-return
      code of the file, detected as described in :mod:`lidar_nav_envs.readers.no_return`
      (81.83 m Intel, 81.91 m Freiburg, 50 m ACES); ranges at or above it are no return. A
      log without codes keeps every range and takes its largest as the maximum range.

``ROBOTLASER1 type start fov res maxrange accuracy remission_mode n r1..rn m e1..em
laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv fsafety ssafety turnaxis
timestamp host logger_timestamp``
    Beam ``i`` at ``start + i * res``, the laser pose is the pose, ranges at or above
    ``maxrange`` are no return. CARMEN prints angles in radians with 6 decimals; a start angle
    or resolution within 1e-4 deg of a multiple of 1/8 deg is taken as that multiple.

Other messages (ODOM, NEFF, PARAM, RLASER, ...: a line starting with an upper-case name),
``#`` comments and blank lines are not read, only counted by kind in
:attr:`RecordedScans.report`; any other line is malformed (``on_error`` decides). Range values
that are not a distance (``nan``, ``inf``, zero, negative, beyond 1000 m) are no return, and
counted there by reason too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lidar_nav_envs.readers._files import text_lines
from lidar_nav_envs.readers._scans import (
    LineError,
    Scan,
    ScanBuilder,
    finite,
    other_line_kind,
    parse_floats,
    parse_int,
)
from lidar_nav_envs.readers.recording import OnError, PathLike, RecordedScans

CARMEN_MESSAGES = ("FLASER", "ROBOTLASER1")
"""The scan messages :func:`read_carmen` reads."""

# beams -> (first beam, step) in degrees, CARMEN's SICK table; other counts span 180 degrees.
_FLASER_FANS = {
    180: (-90.0, 1.0),
    181: (-90.0, 1.0),
    360: (-90.0, 0.5),
    361: (-90.0, 0.5),
    400: (-50.0, 0.25),
    401: (-50.0, 0.25),
}


def flaser_geometry(num_beams: int) -> tuple[float, float]:
    """The first beam's angle and the step between beams (radians) of a FLASER scan.

    See the table in the module docstring: 181, 361 and 401 beams cover their scanner's full
    field of view (180, 180, 100 degrees); 180, 360 and 400 beams are the same scanners with
    the last beam dropped; any other count spans the 180 degrees from -90 to +90 evenly.
    """
    if num_beams < 1:
        raise ValueError(f"num_beams must be positive, got {num_beams}")
    if num_beams in _FLASER_FANS:
        first, step = _FLASER_FANS[num_beams]
        return math.radians(first), math.radians(step)
    step = math.pi / (num_beams - 1) if num_beams > 1 else math.pi
    return -math.pi / 2, step


def read_carmen(
    path: PathLike,
    *,
    max_range: float | None = None,
    messages: Sequence[str] = CARMEN_MESSAGES,
    on_error: OnError = "raise",
) -> RecordedScans:
    """Read the laser scans of a CARMEN log (plain text or gzip, detected by magic bytes).

    Args:
        path: the log file.
        max_range: the sensor's maximum range (metres) for FLASER lines, which do not state
            it: ranges at or above it are no return (state the scanner's no-return code
            here). Default: the ROBOTLASER1 ``maxrange`` if the file has ROBOTLASER1 lines,
            else the lowest of the file's top cluster of no-return codes (see
            :mod:`lidar_nav_envs.readers.no_return`).
        messages: which scan messages to read (``"FLASER"``, ``"ROBOTLASER1"``). A log holding
            both kinds for the same scans should be read with one of them.
        on_error: ``"raise"`` (default) or ``"skip"`` malformed lines (a scan message that
            does not parse, a line that is no CARMEN message).

    Poses are the laser poses stated in the messages (FLASER: the corrected pose ``x y
    theta`` after the ranges); timestamps the messages' ``timestamp`` field (seconds). What
    was not read as scans, and which raw values were read as no return, is in the result's
    :attr:`~lidar_nav_envs.readers.RecordedScans.report`.
    Raises :class:`~lidar_nav_envs.readers.ReaderError` for malformed lines, scans of
    different geometry in one file, a truncated gzip, a folder, or a file without scans, and
    ``FileNotFoundError`` for a missing file.
    """
    path = Path(path)
    kinds = tuple(messages)
    unknown = sorted(set(kinds) - set(CARMEN_MESSAGES))
    if not kinds or unknown:
        raise ValueError(f"messages must be a non-empty subset of {CARMEN_MESSAGES}, got {kinds}")
    if max_range is not None and not (math.isfinite(max_range) and max_range > 0.0):
        raise ValueError(f"max_range must be finite and positive, got {max_range!r}")
    builder = ScanBuilder(path, on_error)
    with text_lines(path, allow_zip=False, what="CARMEN log") as lines:
        for lineno, line in lines:
            tokens = line.split()
            if tokens and tokens[0] in kinds:
                parser = parse_flaser if tokens[0] == "FLASER" else parse_rl1
                builder.parse(lineno, tokens, parser, kind=f"malformed {tokens[0]} lines")
            elif tokens and tokens[0] in CARMEN_MESSAGES:
                builder.other_line(lineno, f"{tokens[0]} lines (not selected by messages)")
            elif (kind := other_line_kind(tokens)) is not None:
                builder.other_line(lineno, kind)
            else:
                builder.bad_line(
                    lineno,
                    f"not a CARMEN message: starts with {tokens[0][:20]!r}, not with a message "
                    "name such as FLASER or ODOM",
                    kind="lines that are not CARMEN messages",
                )
    return builder.finish(max_range, what=" or ".join(kinds))


def _beam_count(tokens: Sequence[str], index: int) -> int:
    if len(tokens) <= index:
        raise LineError(f"{tokens[0]}: too few fields ({len(tokens)})")
    n = parse_int(tokens[index], "beam count")
    if n < 1:
        raise LineError(f"beam count {n} is not positive")
    return n


def parse_flaser(tokens: Sequence[str]) -> Scan:
    """``FLASER n r1..rn x y theta odom_x odom_y odom_theta timestamp host logger_ts``."""
    n = _beam_count(tokens, 1)
    if len(tokens) != n + 11:
        raise LineError(
            f"FLASER with n={n} beams needs {n + 11} fields, got {len(tokens)} "
            f"(the beam count disagrees with the ranges, or fields are missing)"
        )
    ranges = parse_floats(tokens[2 : 2 + n], "range")
    pose = finite(parse_floats(tokens[2 + n : 5 + n], "pose"), "pose")
    timestamp = finite(parse_floats(tokens[8 + n : 9 + n], "timestamp"), "timestamp")
    first, step = flaser_geometry(n)
    return Scan(ranges, first, step, None, pose, float(timestamp[0]))


def parse_rl1(tokens: Sequence[str]) -> Scan:
    """A ROBOTLASER1 line as a scan with the laser pose (see :func:`parse_rl1_with_robot`)."""
    scan, _ = parse_rl1_with_robot(tokens)
    return scan


def parse_rl1_with_robot(tokens: Sequence[str]) -> tuple[Scan, np.ndarray]:
    """``ROBOTLASER1 type start fov res maxrange accuracy remission_mode n r1..rn m e1..em
    laser_pose(3) robot_pose(3) tv rv fsafety ssafety turnaxis timestamp host logger_ts``:
    the scan with the laser pose, and the robot pose of the line."""
    n = _beam_count(tokens, 8)
    if len(tokens) <= 9 + n:
        raise LineError(f"ROBOTLASER1 with n={n} beams: too few fields ({len(tokens)})")
    try:
        m = int(tokens[9 + n])
    except ValueError:
        m = -1
    if m < 0:
        raise LineError(
            f"ROBOTLASER1 with n={n} beams: the remission count after the ranges, "
            f"{tokens[9 + n]!r}, is not a non-negative integer (the beam count disagrees with "
            "the ranges, or fields are missing)"
        )
    if len(tokens) != n + m + 24:
        raise LineError(
            f"ROBOTLASER1 with n={n} beams and {m} remissions needs {n + m + 24} fields, got "
            f"{len(tokens)} (the beam count disagrees with the ranges, or fields are missing)"
        )
    start, fov, res, max_range = finite(parse_floats(tokens[2:6], "geometry"), "geometry")
    del fov  # the beams are start + i * res; fov is (n - 1) * res or n * res by convention
    if not res > 0.0:
        raise LineError(f"angular resolution {res!r} is not positive")
    if not max_range > 0.0:
        raise LineError(f"max range {max_range!r} is not positive")
    ranges = parse_floats(tokens[9 : 9 + n], "range")
    poses = finite(parse_floats(tokens[10 + n + m : 16 + n + m], "pose"), "pose")
    timestamp = finite(parse_floats(tokens[21 + n + m : 22 + n + m], "timestamp"), "timestamp")
    scan = Scan(
        ranges, _snap_angle(start), _snap_angle(res), max_range, poses[:3], float(timestamp[0])
    )
    return scan, poses[3:]


def _snap_angle(radians: float) -> float:
    """An angle printed with 6 decimals, snapped to a multiple of 1/8 deg within 1e-4 deg."""
    degrees = math.degrees(radians)
    nice = round(degrees * 8.0) / 8.0
    return math.radians(nice) if abs(degrees - nice) < 1e-4 else radians
