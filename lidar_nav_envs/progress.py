"""Progress bars for long jobs: tqdm where it is installed, silence where it is not.

One helper for every long job (dataset collection, VAE training, TD3 training, experiments,
encoder benchmarks), so they all look alike and none needs tqdm to work.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, Protocol, TypeVar

T = TypeVar("T")


class Bar(Protocol):
    """What the jobs call on a bar (tqdm's interface)."""

    def update(self, n: int = 1) -> Any: ...
    def set_postfix(self, **values: Any) -> Any: ...
    def close(self) -> Any: ...


BarFactory = Callable[[int, int], Bar]
"""``factory(total, initial) -> bar``: how a job that knows its size asks for a bar."""


def progress_bar(
    total: int, *, initial: int = 0, description: str = "", unit: str = "it"
) -> Bar | None:
    """A tqdm bar over ``total`` steps (``initial`` already done), or ``None`` without tqdm."""
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, initial=initial, desc=description, unit=unit, dynamic_ncols=True)


def bar_factory(description: str, unit: str = "it") -> BarFactory | None:
    """A :data:`BarFactory` drawing tqdm bars titled ``description``, or ``None`` without tqdm."""
    try:
        import tqdm  # noqa: F401
    except ImportError:
        return None

    def factory(total: int, initial: int = 0) -> Bar:
        bar = progress_bar(total, initial=initial, description=description, unit=unit)
        assert bar is not None  # tqdm was importable above
        return bar

    return factory


def track(
    items: Iterable[T],
    *,
    enabled: bool = True,
    description: str = "",
    unit: str = "it",
    leave: bool = False,
) -> Iterable[T]:
    """``items``, wrapped in a tqdm bar when ``enabled`` and tqdm is installed."""
    if not enabled:
        return items
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return items
    return tqdm(items, desc=description, unit=unit, leave=leave, dynamic_ncols=True)


__all__ = ["Bar", "BarFactory", "bar_factory", "progress_bar", "track"]
