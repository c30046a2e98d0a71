"""The recorded-scan form every reader returns: :class:`RecordedScans`, and the reader errors."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from lidar_nav_envs.readers.report import ReadReport
from lidar_nav_envs.sensor import INVALID_RANGE, LidarConfig

OnError = Literal["raise", "skip"]
"""What a reader does with a malformed line or message: raise, or skip it and count it."""

PathLike = str | os.PathLike[str]

FROM_ARRAYS_EXAMPLE = """\
    from lidar_nav_envs.readers import RecordedScans  # ranges (N, B) in metres, 0 = no return
    scans = RecordedScans(ranges=ranges, angles=angles, max_range=30.0, poses=poses, timestamps=t)
    lidar_nav_envs.datasets.import_recording(scans, "data/mine")  # or room={"dataset": scans}
"""
"""Three lines that build a recording of a format of one's own, for the refusals to name."""

_TWO_PI = 2.0 * math.pi


class ReaderError(ValueError):
    """A recording that cannot be read: malformed, truncated, empty, or of the wrong kind."""


class UnknownFormatError(ReaderError):
    """A file of no format the readers know; the message's first line says so, the lines after
    it build a :class:`RecordedScans` from arrays instead (:data:`FROM_ARRAYS_EXAMPLE`)."""


class ReaderWarning(UserWarning):
    """Lines or messages were skipped (``on_error="skip"``), or the poses look inconsistent
    or could not be checked."""


@dataclass(frozen=True, eq=False)
class RecordedScans:
    """Recorded 2D-lidar scans of one sensor, in the project's conventions.

    Attributes:
        ranges: float32 ``(N, B)``, metres; :data:`INVALID_RANGE` (``0.0``) where a beam has no
            valid return (see :mod:`lidar_nav_envs.readers` for each format's rule).
        angles: float64 ``(B,)``, the beam angles in the sensor frame (radians,
            counter-clockwise, 0 = forward), strictly increasing and evenly spaced.
        max_range: the sensor's maximum range (metres); every valid range is at most this.
        poses: float64 ``(N, 3)``, the sensor's world-frame pose ``(x, y, yaw)`` (metres,
            radians; yaw as in the log, not wrapped) at each scan, or ``None`` (ROS bags).
        timestamps: float64 ``(N,)``, seconds (the clock of the log), or ``None``.
        source: name of the file the scans came from.
        report: what the reader passed over: the lines that are not scans, by kind (malformed
            ones skipped with ``on_error="skip"`` among them), and the raw values read as no
            return, by reason (:class:`~lidar_nav_envs.readers.report.ReadReport`; empty for
            a recording built from arrays).

    The arrays are read-only (copies, unless given as read-only arrays of the right dtype).
    Any recording can be built directly from arrays, e.g. from a format of your own::

        RecordedScans(ranges=r, angles=np.radians(np.arange(-90, 90)), max_range=30.0, poses=p)
    """

    ranges: npt.NDArray[np.float32]
    angles: npt.NDArray[np.float64]
    max_range: float
    poses: npt.NDArray[np.float64] | None = None
    timestamps: npt.NDArray[np.float64] | None = None
    source: str = ""
    report: ReadReport = field(default_factory=ReadReport)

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
        if not isinstance(self.report, ReadReport):
            raise TypeError(f"report must be a ReadReport, got {type(self.report).__name__}")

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
    def skipped(self) -> int:
        """Malformed lines or messages skipped (``on_error="skip"``)."""
        return self.report.malformed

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
            report=self.report,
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
            report=self.report,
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
            report=self.report,
        )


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
