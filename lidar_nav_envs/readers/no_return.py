"""Which raw ranges of a log are the scanner's no-return codes, for logs that do not say.

A laser scanner reports "no return" as a code at the top of its range: one value (81.83 m in
the Intel log, 50 m in ACES) or a *cluster* of nearby values (51.05-51.16 m, 81.83-81.89 m,
32.759-32.765 m in other logs), each value far more frequent than any real long return. The
rule of :func:`no_return_threshold`, on the positive finite ranges of a whole file:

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
4. The threshold is the cluster's lowest value: ranges at or above it are no return.

Without an accepted cluster there are no codes (``None``): every range is a return. A log
whose codes this rule misses states its threshold instead (``read_carmen(max_range=...)``,
``lidar-nav import-scans --sensor-max-range``).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

CODE_FACTOR = 20.0
"""A code value is read at least this many times as often as a typical long range."""
CLUSTER_VALUES = 32
"""At most this many distinct values form one cluster of codes."""
CLUSTER_GAP = 0.5
"""Metres between neighbouring codes of one cluster, at most."""
ABOVE_FRACTION = 0.05
"""Readings above a cluster, at most, as a fraction of the cluster's readings."""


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
    return float(distinct[lowest])
