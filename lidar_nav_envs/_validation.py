"""Small checks that turn a bad configuration value into an error naming the field."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields, is_dataclass
from typing import Any, TypeVar

T = TypeVar("T")


def refuse_renamed(what: str, value: Any, renames: Mapping[str, str]) -> None:
    """Raise ``ValueError`` naming the new name if ``value`` is an old one in ``renames``.

    Old names are never aliased: a user who types one learns the current name in one line.
    """
    if isinstance(value, str) and value in renames:
        raise ValueError(f"{what} {value!r} is now called {renames[value]!r}; use that name")


def check_number(
    owner: str,
    name: str,
    value: float,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
) -> None:
    """Raise ``ValueError`` unless ``value`` is a finite number inside the stated range."""
    lo = "[" if low_inclusive else "("
    hi = "]" if high_inclusive else ")"
    allowed = f"{lo}{low:g}, {high:g}{hi}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{owner}.{name} must be a number in {allowed}, got {value!r}")
    ok_low = value >= low if low_inclusive else value > low
    ok_high = value <= high if high_inclusive else value < high
    if not math.isfinite(value) or not (ok_low and ok_high):
        raise ValueError(f"{owner}.{name} must be in {allowed}, got {value!r}")


def check_integer(owner: str, name: str, value: int, *, low: int, high: float = math.inf) -> None:
    """Raise unless ``value`` is an integer in ``[low, high]``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{owner}.{name} must be an integer, got {value!r}")
    if not low <= value <= high:
        raise ValueError(f"{owner}.{name} must be in [{low}, {high:g}], got {value!r}")


def check_interval(
    owner: str, name: str, value: tuple[float, float], *, low: float, high: float = math.inf
) -> None:
    """Raise unless ``value`` is a pair ``(a, b)`` with ``low <= a <= b <= high``."""
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise TypeError(f"{owner}.{name} must be a pair (min, max), got {value!r}")
    for part in value:
        check_number(owner, name, part, low=low, high=high)
    if value[0] > value[1]:
        raise ValueError(f"{owner}.{name} must have min <= max, got {tuple(value)!r}")


def coerce_config(cls: type[T], value: T | Mapping[str, Any] | None, argument: str) -> T:
    """Accept a config dataclass instance, a mapping of its fields, or ``None`` (defaults).

    A mapping with an unknown key raises a ``TypeError`` naming the key and the known fields.
    """
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        known = {f.name for f in fields(cls)} if is_dataclass(cls) else set()
        unknown = sorted(set(value) - known)
        if unknown:
            raise TypeError(
                f"{argument}: unknown field(s) {unknown} for {cls.__name__}; "
                f"known fields: {sorted(known)}"
            )
        converted = {k: tuple(v) if isinstance(v, list) else v for k, v in value.items()}
        return cls(**converted)
    raise TypeError(
        f"{argument} must be a {cls.__name__}, a mapping of its fields or None, "
        f"got {type(value).__name__}"
    )
