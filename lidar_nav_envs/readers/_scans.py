"""Shared by the readers: one parsed scan, the builder that checks a file holds one sensor's
scans, applies the ``on_error`` policy and the no-return rule and reports what it passed over,
and the line and number parsing of text formats."""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs.readers.no_return import find_no_return
from lidar_nav_envs.readers.recording import OnError, ReaderError, ReaderWarning, RecordedScans
from lidar_nav_envs.readers.report import ReadReport, SkippedLines
from lidar_nav_envs.sensor import INVALID_RANGE

_RECORD_NAME = re.compile(r"[A-Z][A-Z0-9_:]*$")
"""How a record of a text log starts: ``FLASER``, ``ODOM``, ``VERTEX_SE2``, ``EDGE_SE2``..."""


class LineError(Exception):
    """A malformed line or message; the reader adds the file name and the line number."""


@dataclass
class Scan:
    """One parsed scan, before the file's no-return rule is applied."""

    ranges: np.ndarray  # float64, raw values from the log
    angle_min: float
    increment: float
    max_range: float | None  # None: not stated (FLASER)
    pose: np.ndarray | None
    timestamp: float
    low: float = 0.0  # ranges below this are no return (ROS range_min)
    inclusive_max: bool = False  # ROS: range_max itself is valid


def other_line_kind(tokens: Sequence[str]) -> str | None:
    """What a line of a text log that is not a scan is (``"blank lines"``, ``"comment
    lines"``, ``"ODOM lines"``), or ``None`` where it is no record at all (malformed)."""
    if not tokens:
        return "blank lines"
    if tokens[0].startswith("#"):
        return "comment lines"
    if _RECORD_NAME.match(tokens[0]):
        return f"{tokens[0]} lines"
    return None


class ScanBuilder:
    """Collects parsed scans, checks they share one geometry, handles ``on_error`` and counts
    the lines (or messages) that are not read as scans, by kind."""

    def __init__(self, path: Path, on_error: OnError, unit: str = "line") -> None:
        check_on_error(on_error)
        self.path = path
        self.on_error = on_error
        self.unit = unit
        self.scans: list[Scan] = []
        self.first_number = 0
        self.skipped = 0  # malformed lines or messages
        self.first_skip = ""
        self._passed: dict[tuple[str, bool], SkippedLines] = {}

    def parse(self, number: int, item: Any, parser: Callable[[Any], Scan], *, kind: str) -> None:
        """Parse one scan; ``kind`` names the malformed ones (``"malformed FLASER lines"``)."""
        try:
            scan = parser(item)
        except LineError as error:
            self.bad_line(number, str(error), kind=kind)
            return
        if self.scans:
            self._check_geometry(number, scan)
        else:
            self.first_number = number
        self.scans.append(scan)

    def bad_line(self, number: int, reason: str, *, kind: str) -> None:
        """A malformed line: raise (``on_error="raise"``) or skip it and count it by kind."""
        if self.on_error == "raise":
            raise ReaderError(f"{self.path}: {self.unit} {number}: {reason}")
        if not self.skipped:
            self.first_skip = f"{self.unit} {number}: {reason}"
        self.skipped += 1
        self._count(kind, f"{self.unit} {number}: {reason}", malformed=True)

    def other_line(self, number: int, kind: str) -> None:
        """A line of another kind than the scans (``"ODOM lines"``): counted, not read."""
        self._count(kind, f"{self.unit} {number}", malformed=False)

    def _count(self, kind: str, first: str, *, malformed: bool) -> None:
        seen = self._passed.get((kind, malformed))
        count = 1 if seen is None else seen.count + 1
        self._passed[kind, malformed] = SkippedLines(
            kind, count, first if seen is None else seen.first, malformed
        )

    def _check_geometry(self, number: int, scan: Scan) -> None:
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
        """The scans as a :class:`RecordedScans`, with the report of what was passed over.

        ``max_range`` (metres), where given, overrides the stated one: ranges at or above it
        are no return. Where neither is there (FLASER), the no-return codes are detected; see
        :mod:`~lidar_nav_envs.readers.no_return` for the whole rule.
        """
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
        angles = first.angle_min + first.increment * np.arange(first.ranges.size)
        stated = next((scan.max_range for scan in self.scans if scan.max_range is not None), None)
        try:
            found = find_no_return(
                raw,
                angles,
                max_range=stated if max_range is None else max_range,
                origin="stated" if max_range is None else "given",
                low=first.low,
                inclusive=first.inclusive_max and max_range is None,
            )
        except ValueError as error:
            raise ReaderError(f"{self.path}: {error}") from None
        ranges = np.where(found.invalid, INVALID_RANGE, raw).astype(np.float32)
        # float32 rounding must not lift a valid range above max_range.
        cap = np.float32(found.max_range)
        if cap > found.max_range:
            cap = np.nextafter(cap, np.float32(0.0))
        np.minimum(ranges, cap, out=ranges)
        poses = [scan.pose for scan in self.scans if scan.pose is not None]
        return RecordedScans(
            ranges=ranges,
            angles=angles,
            max_range=found.max_range,
            poses=np.stack(poses) if len(poses) == len(self.scans) else None,
            timestamps=np.array([scan.timestamp for scan in self.scans]),
            source=self.path.name,
            report=ReadReport(tuple(self._passed.values()), found.reasons),
        )


def check_on_error(on_error: str) -> None:
    if on_error not in ("raise", "skip"):
        raise ValueError(f"on_error must be 'raise' or 'skip', got {on_error!r}")


def describe(error: BaseException) -> str:
    text = str(error)
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def parse_int(token: str, what: str) -> int:
    try:
        return int(token)
    except ValueError:
        raise LineError(f"{what} {token!r} is not an integer") from None


def parse_floats(tokens: Sequence[str], what: str) -> np.ndarray:
    try:
        return np.array(tokens, dtype=np.float64)
    except ValueError:
        for token in tokens:
            try:
                float(token)
            except ValueError:
                raise LineError(f"{what}: {token!r} is not a number") from None
        raise


def finite(values: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise LineError(f"{what} is not finite: {values.tolist()}")
    return values
