"""Whether a recording's poses are globally consistent, or raw odometry, from its revisits.

Scans replayed or mapped together need poses that agree where the robot comes back: corrected
(SLAM-optimised) poses put the same wall of two visits within a few centimetres; raw odometry
drifts, and the walls of a revisit lie 0.1-2 m apart. :func:`pose_consistency` measures this:

* A *revisit* is a pair of scans whose poses are within :data:`REVISIT_RADIUS` metres and
  :data:`REVISIT_TURN` radians of each other, with at least :data:`REVISIT_PATH` metres of
  travelled path between them (the robot went away and came back).
* For up to :data:`REVISIT_PAIRS` revisits, evenly spread over all of them, the end points
  of both scans within :data:`NEAR_RANGE` metres are put in the world frame with their poses,
  and each end point of the first scan is measured to the nearest end point of the second.
  A pair's *misaligned fraction* is the fraction of those distances above
  :data:`MISALIGNED_DISTANCE`; its *misalignment* their median (metres).
* The recording's values are the medians over the pairs. On the corrected Intel, ACES,
  Freiburg 079 logs and Killian Court the misaligned fraction is 5-11 % (occlusions and what
  only one visit sees) and the misalignment 2-4 cm; the same logs with poses drifting by
  0.1-2 degrees of heading per metre travelled give 24-90 % and 0.07-1 m.

Poses are taken as raw odometry when the misaligned fraction exceeds
:data:`MAX_MISALIGNED_FRACTION`. A recording without revisits (a single pass) cannot be
checked and is not flagged.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np

from lidar_nav_envs.readers.recording import ReaderError, ReaderWarning, RecordedScans

REVISIT_RADIUS = 0.5
"""Metres between the two poses of a revisit, at most."""
REVISIT_TURN = math.radians(20.0)
"""Radians of heading between the two poses of a revisit, at most."""
REVISIT_PATH = 5.0
"""Metres of path travelled between the two scans of a revisit, at least."""
REVISIT_PAIRS = 64
"""Revisits measured, at most."""
NEAR_RANGE = 8.0
"""End points farther than this (metres) from the sensor are left out (sparse, noisy)."""
MISALIGNED_DISTANCE = 0.2
"""An end point this far (metres) from every end point of the other visit is misaligned."""
MAX_MISALIGNED_FRACTION = 0.2
"""Median misaligned fraction above which poses are taken as raw odometry."""
_MAX_POSES = 1500  # poses compared pairwise, at most (a regular subsample of longer logs)


class PoseWarning(ReaderWarning):
    """The poses of a recording look like raw odometry (see :mod:`~.readers.poses`)."""


@dataclass(frozen=True)
class PoseConsistency:
    """How well a recording's revisits agree.

    Attributes:
        misaligned_fraction: median over the revisits of the fraction of end points farther
            than :data:`MISALIGNED_DISTANCE` from the other visit's, or ``None`` where the
            recording has no revisits.
        misalignment: median over the revisits of the median end-point distance (metres), or
            ``None``.
        revisits: number of revisit pairs measured.
    """

    misaligned_fraction: float | None
    misalignment: float | None
    revisits: int

    @property
    def odometry_like(self) -> bool:
        """Whether the poses look like raw odometry (misaligned fraction above the limit)."""
        fraction = self.misaligned_fraction
        return fraction is not None and fraction > MAX_MISALIGNED_FRACTION

    def describe(self) -> str:
        if self.misaligned_fraction is None or self.misalignment is None:
            return "no revisits to check the poses on"
        return (
            f"in {self.revisits} revisits {self.misaligned_fraction:.0%} of the wall points lie "
            f"over {MISALIGNED_DISTANCE:g} m from the other visit's, {self.misalignment:.2f} m "
            f"apart in the median (corrected poses: about 10 % and a few cm; the limit is "
            f"{MAX_MISALIGNED_FRACTION:.0%})"
        )


def pose_consistency(recording: RecordedScans) -> PoseConsistency:
    """The revisit misalignment of a recording with poses (see the module docstring)."""
    if recording.poses is None:
        raise ValueError(f"{recording.source or 'the recording'} has no poses to check")
    poses = recording.poses
    step = max(1, math.ceil(len(poses) / _MAX_POSES))
    index = np.arange(0, len(poses), step)
    sample = poses[index]
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))])
    along = travelled[index]
    distance = np.hypot(
        sample[:, None, 0] - sample[None, :, 0], sample[:, None, 1] - sample[None, :, 1]
    )
    turn = np.abs((sample[:, None, 2] - sample[None, :, 2] + math.pi) % (2 * math.pi) - math.pi)
    revisit = (
        (distance <= REVISIT_RADIUS)
        & (turn <= REVISIT_TURN)
        & (along[None, :] - along[:, None] >= REVISIT_PATH)
    )
    first, second = np.nonzero(revisit)
    if not first.size:
        return PoseConsistency(None, None, 0)
    chosen = np.unique(np.linspace(0, first.size - 1, min(REVISIT_PAIRS, first.size)).astype(int))
    fractions, distances = [], []
    for a, b in zip(index[first[chosen]], index[second[chosen]], strict=True):
        points_a, points_b = _end_points(recording, a), _end_points(recording, b)
        if len(points_a) < 10 or len(points_b) < 10:
            continue
        gaps = np.sqrt(((points_a[:, None, :] - points_b[None, :, :]) ** 2).sum(-1)).min(1)
        fractions.append(float(np.mean(gaps > MISALIGNED_DISTANCE)))
        distances.append(float(np.median(gaps)))
    if not fractions:
        return PoseConsistency(None, None, 0)
    return PoseConsistency(float(np.median(fractions)), float(np.median(distances)), len(fractions))


def check_poses(
    recording: RecordedScans, *, action: Literal["raise", "warn"], what: str
) -> PoseConsistency:
    """Measure :func:`pose_consistency`; for odometry-like poses raise a
    :class:`~lidar_nav_envs.readers.ReaderError` or warn a :class:`PoseWarning`.

    ``what`` names what needs consistent poses (it starts the message's advice).
    """
    consistency = pose_consistency(recording)
    if consistency.odometry_like:
        message = (
            f"{recording.source or 'the recording'}: the poses look like raw odometry: "
            f"{consistency.describe()}; {what} needs globally consistent poses: correct them "
            "with a SLAM or scan-matching tool first"
        )
        if action == "raise":
            raise ReaderError(message)
        warnings.warn(message, PoseWarning, stacklevel=3)
    return consistency


def _end_points(recording: RecordedScans, scan: int) -> np.ndarray:
    assert recording.poses is not None
    ranges = recording.ranges[scan].astype(np.float64)
    near = (ranges > 0.0) & (ranges <= NEAR_RANGE)
    x, y, yaw = recording.poses[scan]
    angles = yaw + recording.angles[near]
    return np.column_stack([x + ranges[near] * np.cos(angles), y + ranges[near] * np.sin(angles)])
