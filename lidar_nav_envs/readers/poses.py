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
:data:`MAX_MISALIGNED_FRACTION`.

Drift itself hides revisits: with 1-2 degrees per metre the ACES log has no two poses left
within 0.5 m and 20 degrees. Where no revisit is found, the check looks again at *near
revisits* (:data:`NEAR_REVISITS`: within 2 m and 45 degrees), whose views differ more (19-33 %
misaligned on the four corrected recordings, 74-97 % with 0.3-2 degrees per metre of drift),
with a limit of 50 %. A recording without either (a single pass) cannot be checked: the
result says so (``"no revisits, not checked"``), and :func:`check_poses` warns.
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


@dataclass(frozen=True)
class RevisitSearch:
    """Which scan pairs are revisits, and when their misalignment means raw odometry.

    Attributes:
        radius: metres between the two poses, at most.
        turn: radians of heading between the two poses, at most.
        limit: a median misaligned fraction above this is raw odometry.
    """

    radius: float
    turn: float
    limit: float


REVISITS = RevisitSearch(REVISIT_RADIUS, REVISIT_TURN, MAX_MISALIGNED_FRACTION)
"""Revisits proper: the same place seen again."""
NEAR_REVISITS = RevisitSearch(2.0, math.radians(45.0), 0.5)
"""Near revisits, looked at where there are no revisits proper (see the module docstring)."""
_NO_REVISITS = (
    f"the robot never came back within {NEAR_REVISITS.radius:g} m and "
    f"{math.degrees(NEAR_REVISITS.turn):g} deg of a pose after {REVISIT_PATH:g} m of path"
)


class PoseWarning(ReaderWarning):
    """The poses of a recording look like raw odometry, or could not be checked (see
    :mod:`~.readers.poses`)."""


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
        search: the revisits measured: :data:`REVISITS`, or :data:`NEAR_REVISITS` where the
            recording has no revisits proper.
    """

    misaligned_fraction: float | None
    misalignment: float | None
    revisits: int
    search: RevisitSearch = REVISITS

    @property
    def checked(self) -> bool:
        """Whether there were revisits to check the poses on."""
        return self.misaligned_fraction is not None

    @property
    def odometry_like(self) -> bool:
        """Whether the poses look like raw odometry (misaligned fraction above the limit)."""
        fraction = self.misaligned_fraction
        return fraction is not None and fraction > self.search.limit

    @property
    def verdict(self) -> str:
        """The result in a few words: consistent, like raw odometry, or not checked."""
        if not self.checked:
            return "no revisits, not checked"
        return "like raw odometry" if self.odometry_like else "consistent"

    def describe(self) -> str:
        if self.misaligned_fraction is None or self.misalignment is None:
            return f"no revisits, not checked ({_NO_REVISITS})"
        near = "" if self.search == REVISITS else " near"
        return (
            f"in {self.revisits}{near} revisits (poses within {self.search.radius:g} m and "
            f"{math.degrees(self.search.turn):g} deg) {self.misaligned_fraction:.0%} of the "
            f"wall points lie over {MISALIGNED_DISTANCE:g} m from the other visit's, "
            f"{self.misalignment:.2f} m apart in the median (the limit is "
            f"{self.search.limit:.0%}; corrected poses: "
            f"{'about 10%' if self.search == REVISITS else '20-35%'} and a few cm)"
        )


def pose_consistency(recording: RecordedScans) -> PoseConsistency:
    """The revisit misalignment of a recording with poses (see the module docstring)."""
    if recording.poses is None:
        raise ValueError(f"{recording.source or 'the recording'} has no poses to check")
    for search in (REVISITS, NEAR_REVISITS):
        consistency = _measure(recording, search)
        if consistency.checked:
            return consistency
    return PoseConsistency(None, None, 0)


def _measure(recording: RecordedScans, search: RevisitSearch) -> PoseConsistency:
    assert recording.poses is not None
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
        (distance <= search.radius)
        & (turn <= search.turn)
        & (along[None, :] - along[:, None] >= REVISIT_PATH)
    )
    first, second = np.nonzero(revisit)
    none = PoseConsistency(None, None, 0, search)
    if not first.size:
        return none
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
        return none
    return PoseConsistency(
        float(np.median(fractions)), float(np.median(distances)), len(fractions), search
    )


def check_poses(
    recording: RecordedScans, *, action: Literal["raise", "warn"], what: str
) -> PoseConsistency:
    """Measure :func:`pose_consistency`; for odometry-like poses raise a
    :class:`~lidar_nav_envs.readers.ReaderError` or warn a :class:`PoseWarning`, and warn one
    where the poses could not be checked (no revisits).

    ``what`` names what needs consistent poses (it starts the message's advice).
    """
    consistency = pose_consistency(recording)
    source = recording.source or "the recording"
    if consistency.odometry_like:
        message = (
            f"{source}: the poses look like raw odometry: {consistency.describe()}; {what} "
            "needs globally consistent poses: correct them with a SLAM or scan-matching tool "
            "first"
        )
        if action == "raise":
            raise ReaderError(message)
        warnings.warn(message, PoseWarning, stacklevel=3)
    elif not consistency.checked:
        warnings.warn(
            f"{source}: the poses could not be checked: {_NO_REVISITS}; {what} needs globally "
            "consistent poses: make sure they are corrected (SLAM), not raw odometry",
            PoseWarning,
            stacklevel=3,
        )
    return consistency


def _end_points(recording: RecordedScans, scan: int) -> np.ndarray:
    assert recording.poses is not None
    ranges = recording.ranges[scan].astype(np.float64)
    near = (ranges > 0.0) & (ranges <= NEAR_RANGE)
    x, y, yaw = recording.poses[scan]
    angles = yaw + recording.angles[near]
    return np.column_stack([x + ranges[near] * np.cos(angles), y + ranges[near] * np.sin(angles)])
