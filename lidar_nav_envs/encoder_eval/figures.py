"""The benchmark's figures: ``reconstructions.png`` and ``errors.png``.

Drawn with matplotlib's object API (:func:`lidar_nav_envs.plotting.new_figure`), so the user's
backend is never switched; without matplotlib the run records that the figures were skipped.
In the images, rows run along the robot's x axis (forward is up) and columns along its y axis
(left is left), as :func:`~lidar_nav_envs.preprocessing.occupancy_images` draws them; the robot
sits at the corner between pixels ``size / 2 - 1`` and ``size / 2``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from lidar_nav_envs.datasets import ScanDataset
from lidar_nav_envs.encoder_eval.reconstruction import RECONSTRUCTION_METRICS
from lidar_nav_envs.plotting import MISSING_MATPLOTLIB, new_figure, plotting_available, save_figure
from lidar_nav_envs.preprocessing import OccupancyImageConfig, occupancy_images

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]

FIGURE_SCANS = 3
"""Test scans shown in ``reconstructions.png``."""

TRUE_POSITIVE_COLOUR = (0.0, 0.0, 0.0)
FALSE_POSITIVE_COLOUR = (0.85, 0.1, 0.1)
FALSE_NEGATIVE_COLOUR = (0.1, 0.3, 0.9)
ROBOT_COLOUR = "tab:orange"
POLE_COLOUR = "gold"

ERROR_TITLES = {"fp": "FP (pixels)", "fn": "FN (pixels)", "mse": "MSE (sum over pixels)"}


@dataclass(frozen=True)
class FigureInputs:
    """What the figures show.

    Attributes:
        test: the test split (true images, pole positions).
        kept: ``{encoder: {scan index: (truth, sample)}}`` bool images of the figure's scans.
        per_scan: ``{encoder: {"fp", "fn", "mse": (N,)}}`` per-scan errors on the test split.
        figure_scans: the test scans of ``reconstructions.png`` (one row each).
        labels: the encoders with reconstructions, in column order.
        configs: each encoder's true-image geometry.
        default_config: the geometry of the first column without any encoder.
    """

    test: ScanDataset
    kept: Mapping[str, Mapping[int, tuple[BoolArray, BoolArray]]]
    per_scan: Mapping[str, Mapping[str, FloatArray]]
    figure_scans: Sequence[int]
    labels: Sequence[str]
    configs: Mapping[str, OccupancyImageConfig]
    default_config: OccupancyImageConfig


@dataclass(frozen=True)
class _Panel:
    title: str
    truth: BoolArray
    sample: BoolArray | None
    note: str
    config: OccupancyImageConfig


def write_figures(out: Path, inputs: FigureInputs) -> dict[str, str]:
    """Write both figures into ``out``; ``{"reconstructions", "errors"}`` paths, or
    ``{"figures_skipped": why}`` without matplotlib."""
    if not plotting_available():
        return {"figures_skipped": MISSING_MATPLOTLIB}
    save_figure(out / "reconstructions.png", reconstructions_figure(inputs))
    save_figure(out / "errors.png", errors_figure(inputs))
    return {
        "reconstructions": str(out / "reconstructions.png"),
        "errors": str(out / "errors.png"),
    }


# -- reconstructions.png ------------------------------------------------------------------------


def overlay(truth: BoolArray, sample: BoolArray | None) -> np.ndarray:
    """An RGB float image: true positives black, false positives red, false negatives blue."""
    rgb = np.ones((*truth.shape, 3), dtype=np.float32)
    if sample is None:
        rgb[truth] = TRUE_POSITIVE_COLOUR
        return rgb
    rgb[sample & truth] = TRUE_POSITIVE_COLOUR
    rgb[sample & ~truth] = FALSE_POSITIVE_COLOUR
    rgb[~sample & truth] = FALSE_NEGATIVE_COLOUR
    return rgb


def crop(images: Sequence[BoolArray], margin: int = 8) -> tuple[slice, slice]:
    """Rows and columns holding every occupied pixel of ``images`` and the centre (the robot)."""
    size_r, size_c = images[0].shape
    rows = [size_r // 2 - 1, size_r // 2]
    cols = [size_c // 2 - 1, size_c // 2]
    for image in images:
        r, c = np.nonzero(image)
        if len(r):
            rows += [int(r.min()), int(r.max())]
            cols += [int(c.min()), int(c.max())]
    return (
        slice(max(0, min(rows) - margin), min(size_r, max(rows) + margin + 1)),
        slice(max(0, min(cols) - margin), min(size_c, max(cols) + margin + 1)),
    )


def _row_panels(inputs: FigureInputs, index: int) -> list[_Panel]:
    """The true image of test scan ``index``, then each encoder's sample over its truth."""
    truth_config = inputs.configs[inputs.labels[0]] if inputs.labels else inputs.default_config
    test = inputs.test
    panels = [
        _Panel(
            f"true image (scan {index})",
            occupancy_images(test.ranges[index], test.lidar_config(), truth_config),
            None,
            "",
            truth_config,
        )
    ]
    for label in inputs.labels:
        truth, sample = inputs.kept[label][index]
        fp = int(inputs.per_scan[label]["fp"][index])
        fn = int(inputs.per_scan[label]["fn"][index])
        panels.append(_Panel(label, truth, sample, f"FP {fp}, FN {fn}", inputs.configs[label]))
    return panels


def _marker(axis, column: float, row: float, colour: str) -> None:
    axis.plot(
        column,
        row,
        "o",
        markersize=9,
        markerfacecolor="none",
        markeredgecolor=colour,
        markeredgewidth=1.8,
    )


def _draw_panel(
    axis, panel: _Panel, window: tuple[slice, slice], pole_xy_m: tuple[float, float]
) -> None:
    """One panel: the overlay in ``window``, the robot and (where inside) the target pole."""
    axis.set_xticks([])
    axis.set_yticks([])
    crop_r, crop_c = window
    axis.imshow(overlay(panel.truth, panel.sample)[crop_r, crop_c], interpolation="nearest")
    # The robot centre is the corner between pixels size/2 - 1 and size/2.
    centre = panel.config.size / 2 - 0.5
    _marker(axis, centre - crop_c.start, centre - crop_r.start, ROBOT_COLOUR)
    x, y = pole_xy_m
    pole_row = centre - x / panel.config.resolution - crop_r.start
    pole_col = centre - y / panel.config.resolution - crop_c.start
    height, width = crop_r.stop - crop_r.start, crop_c.stop - crop_c.start
    if 0 <= pole_row < height and 0 <= pole_col < width:
        _marker(axis, pole_col, pole_row, POLE_COLOUR)
    axis.set_title(f"{panel.title}\n{panel.note}" if panel.note else panel.title, fontsize=7)


def _legend_handles() -> list:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    def ring(colour: str, label: str) -> Line2D:
        return Line2D(
            [],
            [],
            marker="o",
            linestyle="",
            markerfacecolor="none",
            markeredgecolor=colour,
            label=label,
        )

    return [
        Patch(color=TRUE_POSITIVE_COLOUR, label="occupied in both (true positive)"),
        Patch(color=FALSE_POSITIVE_COLOUR, label="false positive"),
        Patch(color=FALSE_NEGATIVE_COLOUR, label="false negative"),
        ring(ROBOT_COLOUR, "robot"),
        ring(POLE_COLOUR, "target pole"),
    ]


def reconstructions_figure(inputs: FigureInputs):
    """Per figure scan (a row) the true image, then each encoder's sample over its truth."""
    columns = 1 + len(inputs.labels)
    rows = max(1, len(inputs.figure_scans))
    figure, axes = new_figure(
        rows, columns, figsize=(max(2.8 * columns, 8.0), 3.1 * rows + 0.6), dpi=110, squeeze=False
    )
    for row, index in enumerate(inputs.figure_scans):
        panels = _row_panels(inputs, index)
        same_geometry = len({panel.truth.shape for panel in panels}) == 1
        row_window = crop(
            [image for p in panels for image in (p.truth, p.sample) if image is not None]
        )
        pole = tuple(float(v) for v in inputs.test.target_relative[index])
        for axis, panel in zip(axes[row], panels, strict=True):
            # One window per row (the union of all panels) unless the geometries differ.
            window = (
                row_window
                if same_geometry
                else crop([panel.truth] + ([panel.sample] if panel.sample is not None else []))
            )
            _draw_panel(axis, panel, window, pole)
    figure.legend(handles=_legend_handles(), loc="lower center", ncol=5, fontsize=7, frameon=False)
    figure.suptitle(
        "Reconstruction samples (decoded from the posterior mean), cropped to the occupied area",
        fontsize=9,
    )
    figure.tight_layout(rect=(0, 0.05, 1, 0.97))
    return figure


# -- errors.png ---------------------------------------------------------------------------------


def errors_figure(inputs: FigureInputs):
    """Box plots of the per-scan FP, FN, MSE per encoder on the test split."""
    labels = inputs.labels
    figure, axes = new_figure(1, 3, figsize=(4.0 * 3, 3.6), dpi=110, squeeze=False)
    for axis, metric in zip(axes[0], RECONSTRUCTION_METRICS, strict=True):
        axis.set_title(ERROR_TITLES[metric], fontsize=9)
        if not labels:
            axis.text(0.5, 0.5, "no encoder with a decoder", ha="center", va="center")
            axis.set_xticks([])
            continue
        axis.boxplot([inputs.per_scan[label][metric] for label in labels])
        axis.set_xticks(range(1, len(labels) + 1), labels, rotation=20, ha="right", fontsize=7)
        axis.grid(alpha=0.3, axis="y")
    figure.suptitle(f"Per-scan reconstruction errors on the test split ({len(inputs.test)} scans)")
    figure.tight_layout()
    return figure


__all__ = [
    "FIGURE_SCANS",
    "FigureInputs",
    "crop",
    "errors_figure",
    "overlay",
    "reconstructions_figure",
    "write_figures",
]
