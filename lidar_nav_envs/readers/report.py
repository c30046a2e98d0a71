"""What a reader did besides returning scans: the lines it did not read as scans, and the raw
values it read as no return. Kept with the scans (:attr:`RecordedScans.report`), summed up by
``lidar-nav import-scans`` and stored in the manifest of an imported dataset folder."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

LISTED_VALUES = 8
"""A report lists at most this many values per reason (the most read ones)."""


@dataclass(frozen=True)
class SkippedLines:
    """Lines (or messages) of one kind that were not read as scans.

    Attributes:
        kind: what they are, e.g. ``"ODOM lines"``, ``"comment lines"``, ``"malformed FLASER
            lines"``.
        count: how many.
        first: the first of them: ``"line 5"``, or for malformed lines what is wrong with it
            (``"line 5: range: 'x' is not a number"``).
        malformed: whether they are malformed lines that ``on_error="skip"`` skipped, rather
            than lines of another kind, which every reader passes over.
    """

    kind: str
    count: int
    first: str
    malformed: bool = False

    def describe(self) -> str:
        first = f" (the first: {self.first})" if self.malformed else ""
        return f"{self.kind}: {self.count}{first}"


@dataclass(frozen=True)
class NoReturnValues:
    """Raw range values of a file read as no return, for one reason.

    Attributes:
        reason: why, e.g. ``"no-return codes (81.83 m and up)"``, ``"not finite"``.
        values: ``(raw value in metres, readings)`` of the most read values (at most
            :data:`LISTED_VALUES`), in increasing order of value; ``nan`` and ``inf`` as such.
        readings: the readings for this reason, of all values (listed or not).
        distinct: the distinct values for this reason, listed or not.
    """

    reason: str
    values: tuple[tuple[float, int], ...]
    readings: int
    distinct: int

    @classmethod
    def of(cls, reason: str, raw: npt.ArrayLike) -> NoReturnValues:
        """The entry for the raw values ``raw`` (metres, one per reading, any shape)."""
        values = np.asarray(raw, dtype=np.float64).reshape(-1)
        nan = np.isnan(values)
        distinct, counts = np.unique(values[~nan], return_counts=True)
        pairs = [(float(value), int(count)) for value, count in zip(distinct, counts, strict=True)]
        if nan.any():
            pairs.append((math.nan, int(nan.sum())))
        most_read = sorted(pairs, key=lambda pair: -pair[1])[:LISTED_VALUES]
        listed = sorted(most_read, key=lambda pair: (not math.isnan(pair[0]), pair[0]))
        return cls(reason, tuple(listed), int(values.size), len(pairs))

    def describe(self) -> str:
        listed = ", ".join(f"{_metres(value)} x {count}" for value, count in self.values)
        rest = self.distinct - len(self.values)
        if rest:
            listed += f" and {rest} more value(s), {self.readings} readings in all"
        elif self.distinct > 1:
            listed += f" ({self.readings} readings in all)"
        return f"{self.reason}: {listed}"


@dataclass(frozen=True)
class ReadReport:
    """What a reader did with a file besides returning its scans.

    Attributes:
        skipped: the lines or messages not read as scans, by kind.
        no_return: the raw values read as no return, by reason (see
            :mod:`lidar_nav_envs.readers.no_return`).
    """

    skipped: tuple[SkippedLines, ...] = ()
    no_return: tuple[NoReturnValues, ...] = ()

    @property
    def malformed(self) -> int:
        """Malformed lines or messages skipped (``on_error="skip"``)."""
        return sum(lines.count for lines in self.skipped if lines.malformed)

    def lines(self) -> list[str]:
        """The report in words, one line per subject (empty where there is nothing to say)."""
        out = []
        other = [lines.describe() for lines in self.skipped if not lines.malformed]
        if other:
            out.append(f"not read as scans: {'; '.join(other)}")
        malformed = [lines.describe() for lines in self.skipped if lines.malformed]
        if malformed:
            out.append(f"skipped as malformed: {'; '.join(malformed)}")
        out.extend(f"no return: {values.describe()}" for values in self.no_return)
        return out

    def as_json(self) -> dict[str, Any]:
        """The report as JSON data (``nan`` and ``inf`` values as strings)."""
        return {
            "skipped": [
                {"kind": s.kind, "count": s.count, "first": s.first, "malformed": s.malformed}
                for s in self.skipped
            ],
            "no_return": [
                {
                    "reason": n.reason,
                    "values": [[_json_number(value), count] for value, count in n.values],
                    "readings": n.readings,
                    "distinct": n.distinct,
                }
                for n in self.no_return
            ],
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> ReadReport:
        """The report that :meth:`as_json` wrote."""
        return cls(
            skipped=tuple(SkippedLines(**entry) for entry in data["skipped"]),
            no_return=tuple(
                NoReturnValues(
                    reason=entry["reason"],
                    values=tuple((float(value), int(count)) for value, count in entry["values"]),
                    readings=int(entry["readings"]),
                    distinct=int(entry["distinct"]),
                )
                for entry in data["no_return"]
            ),
        )


def _metres(value: float) -> str:
    return f"{value:g}" if math.isnan(value) or math.isinf(value) else f"{value:.6g} m"


def _json_number(value: float) -> float | str:
    return value if math.isfinite(value) else str(value)
