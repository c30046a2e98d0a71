"""Which raw ranges of a file are no return, and which are the no-return codes of a log that
does not say.

:func:`find_no_return` applies the rule of every reader to a file's raw ranges (metres), in
this order, and reports each reason with the values it caught and their counts
(:class:`~lidar_nav_envs.readers.report.NoReturnValues`):

1. *Not a distance*: values that are not finite (``nan``, ``inf``), zero or negative, or
   beyond :data:`LONGEST_RANGE` (no lidar measures that far: ``1e9`` is a corrupt value), and
   -- ROS -- below the stated ``range_min``.
2. *The maximum range*: ranges at or above the maximum range a file states (CARMEN
   ``ROBOTLASER1``, g2o; above it for ROS ``range_max``) or a reader is given; where there is
   neither (CARMEN ``FLASER``), from the lowest no-return code up, found by
   :func:`no_return_threshold` (below).
3. *Dead beams*: a beam that reads one and the same value in every scan where it has a return
   (at least :data:`CONSTANT_SCANS` scans), while nearly all other beams vary (at most
   :data:`CONSTANT_FRACTION` of the beams are constant), and that value is at least half the
   maximum range, is a code of that beam, not a measurement: a wall never stays put to the
   centimetre while the robot moves (one log's +90 degree beam reads 50.000 m in all its 861
   scans). A beam constant at a short range (part of the robot in view) is kept.

Where no code is found and no maximum is stated, every range left is a return and the largest
is the maximum range.

Finding the codes of a log that states no maximum range
-------------------------------------------------------
A laser scanner reports "no return" as a code at the top of its range, more frequent than any
real long return: one value or a *cluster* of nearby values. These are the codes seen in real
logs, and why they are codes:

* SICK LMS scanners send 13- or 15-bit values in cm or mm and keep the top values of that
  range for errors (no echo, dazzle, overflow...): 81.83-81.91 m (8183-8191 cm: 81.83 m in the
  Intel log, 81.91 m in Freiburg 079, 81.83 m read 5 times beside another log's 81.91 m) and
  32.759-32.765 m (mm, in another log);
* CARMEN logs of a scanner capped at 50 m store no return as 50 m (ACES) or as values just
  above it, 50.01-51.2 m (Killian Court; runs of 51.14-51.16 m with lone 51.09-51.10 m beside
  them in other logs of that scanner).

The rule of :func:`no_return_threshold`, on the positive finite ranges of a whole file:

1. The *background* is the typical number of readings per distinct value in the upper half of
   the ranges (``[max / 2, max]``): the median count, over the distinct values there, leaving
   out the :data:`CLUSTER_VALUES` most frequent ones (a cluster of codes never holds more), or
   0 where no other value is left.
2. A *code* is a value read at least twice and at least :data:`CODE_FACTOR` times the
   background.
3. The *top cluster* is the highest code together with every code reached from it downwards
   in steps of at most :data:`CLUSTER_GAP` metres. It is accepted only if the readings above
   its highest code are at most :data:`ABOVE_FRACTION` of its own readings (codes sit at the
   top of the range; a pile-up of real returns has longer returns above it).
4. *Values beside the codes*: the values less than :data:`CLUSTER_GAP` below the cluster's
   lowest code join it where each is read at least :data:`BESIDE_READINGS` times and all of
   them lie more than :data:`CLUSTER_GAP` above every lower value: a scanner's rarer codes
   (81.83 m beside 81.91 m, 51.09 m beside 51.14 m) sit apart from the real returns like this,
   while long real returns, mostly read once, reach up to the codes (ACES: 49.66-49.91 m
   below its 50 m code are kept).
5. The threshold is the lowest value of the cluster: ranges at or above it are no return.

Without an accepted cluster there are no codes (``None``). A log whose codes this rule misses
states its threshold instead (``read_carmen(max_range=...)``, ``lidar-nav import-scans
--sensor-max-range``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from lidar_nav_envs.readers.report import NoReturnValues

CODE_FACTOR = 20.0
"""A code value is read at least this many times as often as a typical long range."""
CLUSTER_VALUES = 32
"""At most this many distinct values form one cluster of codes."""
CLUSTER_GAP = 0.5
"""Metres between neighbouring codes of one cluster, at most."""
ABOVE_FRACTION = 0.05
"""Readings above a cluster, at most, as a fraction of the cluster's readings."""
BESIDE_READINGS = 2
"""A value beside the codes is read at least this many times to join them."""
LONGEST_RANGE = 1000.0
"""Metres; a longer raw range is no return (no lidar measures that far; the longest
:class:`~lidar_nav_envs.sensor.LidarConfig` range too)."""
CONSTANT_SCANS = 20
"""A dead beam reads its one value in at least this many scans."""
CONSTANT_FRACTION = 0.1
"""Constant beams, at most, as a fraction of the beams, for them to be dead beams (where more
are constant, the robot stood still)."""


def no_return_threshold(ranges: npt.ArrayLike) -> float | None:
    """The lowest no-return code of a log's raw ranges (metres), or ``None`` if it has none.

    Args:
        ranges: the raw ranges of a whole file (any shape; non-finite and non-positive values
            are ignored), in metres.

    See the module docstring for the rule.
    """
    values = np.asarray(ranges, dtype=np.float64).reshape(-1)
    values = values[np.isfinite(values) & (values > 0.0)]
    if not values.size:
        return None
    distinct, counts = np.unique(values, return_counts=True)
    upper = distinct >= distinct[-1] / 2
    upper_counts = np.sort(counts[upper])[::-1][CLUSTER_VALUES:]
    background = float(np.median(upper_counts)) if upper_counts.size else 0.0
    code = (counts >= 2) & (counts >= CODE_FACTOR * background)
    code_index = np.flatnonzero(code)
    if not code_index.size:
        return None
    top = code_index[-1]
    lowest = top
    for index in code_index[::-1][1:]:
        if distinct[lowest] - distinct[index] > CLUSTER_GAP:
            break
        lowest = index
    cluster_readings = int(counts[lowest : top + 1][code[lowest : top + 1]].sum())
    above_readings = int(counts[top + 1 :].sum())
    if above_readings > ABOVE_FRACTION * cluster_readings:
        return None
    beside = np.flatnonzero(
        (distinct < distinct[lowest]) & (distinct > distinct[lowest] - CLUSTER_GAP)
    )
    if beside.size and np.all(counts[beside] >= BESIDE_READINGS):
        apart = beside[0] == 0 or distinct[beside[0]] - distinct[beside[0] - 1] > CLUSTER_GAP
        if apart:
            lowest = int(beside[0])
    return float(distinct[lowest])


@dataclass(frozen=True, eq=False)
class NoReturn:
    """Which raw ranges of a file are no return, and why (see :func:`find_no_return`).

    Attributes:
        invalid: bool, the shape of the raw ranges: True where a range is no return.
        max_range: the maximum range (metres): every range left is at most this.
        reasons: the values read as no return, by reason, in the order of the rule.
    """

    invalid: npt.NDArray[np.bool_]
    max_range: float
    reasons: tuple[NoReturnValues, ...]


def find_no_return(
    raw: npt.ArrayLike,
    angles: npt.ArrayLike,
    *,
    max_range: float | None = None,
    origin: Literal["stated", "given"] = "given",
    low: float = 0.0,
    inclusive: bool = False,
) -> NoReturn:
    """Apply the no-return rule of the module docstring to a file's raw ranges.

    Args:
        raw: the raw ranges ``(N, B)`` of a whole file, metres.
        angles: the beam angles ``(B,)`` in the sensor frame (radians; they name dead beams).
        max_range: the maximum range (metres), or ``None`` to find the no-return codes.
        origin: whether the file states ``max_range`` or the reader was given it (the words of
            the report).
        low: ranges below this are no return (metres; ROS ``range_min``).
        inclusive: ``max_range`` itself is a valid range (ROS ``range_max``).

    Raises ``ValueError`` where no range is left to take as the maximum range.
    """
    values = np.asarray(raw, dtype=np.float64)
    invalid = np.zeros(values.shape, dtype=bool)
    reasons: list[NoReturnValues] = []

    def mark(mask: np.ndarray, reason: str) -> None:
        mask = mask & ~invalid
        if mask.any():
            reasons.append(NoReturnValues.of(reason, values[mask]))
            invalid[mask] = True

    with np.errstate(invalid="ignore"):
        mark(~np.isfinite(values), "not finite")
        mark(values <= 0.0, "zero or negative")
        mark(values > LONGEST_RANGE, f"beyond {LONGEST_RANGE:g} m")
        if low > 0.0:
            mark(values < low, f"below the stated minimum range {low:g} m")
    if max_range is None:
        threshold = no_return_threshold(values[~invalid])
        if threshold is not None:
            max_range = threshold
            mark(values >= threshold, f"no-return codes ({threshold:g} m and up)")
    elif inclusive:
        mark(values > max_range, f"above the {origin} maximum range {max_range:g} m")
    else:
        mark(values >= max_range, f"at or above the {origin} maximum range {max_range:g} m")
    longest = max_range if max_range is not None else _longest_return(values, invalid)
    for beam in dead_beams(np.where(invalid, 0.0, values), far=longest / 2):
        column = np.zeros(values.shape, dtype=bool)
        column[:, beam] = True
        degrees = math.degrees(float(np.asarray(angles)[beam]))
        mark(column, f"beam {beam + 1} ({degrees:+.4g} deg) reads one value in every scan")
    if max_range is None:  # no codes: every range left is a return
        max_range = _longest_return(values, invalid)
    return NoReturn(invalid, float(max_range), tuple(reasons))


def _longest_return(values: np.ndarray, invalid: np.ndarray) -> float:
    if invalid.all():
        raise ValueError("no range is a return, none to take as the maximum range")
    return float(values[~invalid].max())


def dead_beams(ranges: npt.ArrayLike, *, far: float) -> list[int]:
    """The dead beams of ranges ``(N, B)`` (metres, 0 = no return): each reads one value of at
    least ``far`` metres in every scan where it has a return (see the module docstring)."""
    values = np.asarray(ranges, dtype=np.float64)
    scans, beams = values.shape
    if scans < CONSTANT_SCANS:
        return []
    returns = values > 0.0
    highest = values.max(axis=0, initial=0.0)
    lowest = np.where(returns, values, np.inf).min(axis=0, initial=np.inf)
    constant = (returns.sum(axis=0) >= CONSTANT_SCANS) & (highest == lowest)
    if constant.sum() > CONSTANT_FRACTION * beams:
        return []
    return [int(beam) for beam in np.flatnonzero(constant & (highest >= far))]
