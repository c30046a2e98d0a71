"""Figures without pyplot: matplotlib's object API, so the user's backend is never switched.

Every figure the project writes (learning curves, experiment curves, encoder-benchmark figures,
pole-metric curves) is made with :func:`new_figure` and written with :func:`save_figure`.
``matplotlib.figure.Figure`` renders through its own Agg canvas when saved, so importing the
library (or running a job inside a notebook) leaves ``matplotlib.get_backend()`` unchanged and
opens no window. matplotlib is optional (the ``[plot]`` extra): :func:`plotting_available` tells
the jobs whether to draw or to note that figures were skipped.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

from lidar_nav_envs.io import atomic_write

MISSING_MATPLOTLIB = "matplotlib not installed: pip install 'lidar-nav-envs[plot]'"
"""What a job records instead of a figure when matplotlib is missing."""


def plotting_available() -> bool:
    """Whether matplotlib can be imported."""
    try:
        import matplotlib.figure  # noqa: F401
    except ImportError:
        return False
    return True


def new_figure(
    nrows: int = 1,
    ncols: int = 1,
    *,
    figsize: tuple[float, float] = (6.4, 4.0),
    dpi: int = 120,
    squeeze: bool = True,
    **subplot_kw: Any,
):
    """``(figure, axes)`` like ``pyplot.subplots``, without pyplot's global state.

    ``figsize`` is in inches, ``dpi`` in pixels per inch; ``axes`` is one ``Axes`` or an array of
    them (``squeeze`` as in pyplot). Raises ``ImportError`` without matplotlib.
    """
    from matplotlib.figure import Figure

    figure = Figure(figsize=figsize, dpi=dpi)
    axes = figure.subplots(nrows, ncols, squeeze=squeeze, subplot_kw=subplot_kw or None)
    return figure, axes


def save_figure(path: str | os.PathLike, figure) -> Path:
    """Write ``figure`` as a PNG at ``path``, atomically (a failed write keeps the old file)."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    with atomic_write(path) as handle:
        handle.write(buffer.getvalue())
    return Path(path)


__all__ = ["MISSING_MATPLOTLIB", "new_figure", "plotting_available", "save_figure"]
