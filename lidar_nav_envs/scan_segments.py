"""Scan segmentation: which beams of a scan lie on small objects standing in front of others.

A scan is cut into *segments* of consecutive beams wherever the distance between two
neighbouring end points jumps (an occlusion edge). A segment is a **small foreground object**
when its end points span less than ``max_width`` metres and both beams just outside it reach
farther than every beam inside it: a pole, a box or a table leg in front of the wall behind it.
Walls, corners and the robot's surroundings at large form long segments and are never small.

This is what the paper's target pole is to the lidar: in a 4-8 m room a 0.2 m pole is 5-15
beams of 1080 (about 1 %) and 5-10 pixels of the 320 x 320 occupancy image against several
hundred wall pixels. :func:`small_object_weights` turns the mask into per-beam loss weights, the
small change that lets a VAE's likelihood count small obstacles (see the
``small_object_weight`` training option), without any knowledge of where the target is.

Plain numpy, vectorised over the batch; metres and radians, robot frame, as in
:mod:`lidar_nav_envs.preprocessing`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lidar_nav_envs._validation import check_number
from lidar_nav_envs.preprocessing import fill_invalid_ranges, scan_end_points
from lidar_nav_envs.sensor import LidarConfig

BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class SmallObjectRule:
    """When a run of beams counts as a small foreground object.

    Attributes:
        max_width: metres; a segment whose first and last end points are closer than this is
            small (the paper's poles are 0.1-0.4 m across; a 0.4 m square seen corner-on spans
            0.57 m, hence 0.6 m by default).
        jump: metres; neighbouring end points farther apart than ``max(jump, jump_fraction *
            range)`` belong to different segments.
        jump_fraction: the part of the jump threshold that grows with the range (beams spread
            with distance: at 10 m, 0.25 degrees apart is 4.4 cm).
    """

    max_width: float = 0.6
    jump: float = 0.25
    jump_fraction: float = 0.05

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_number(name, "max_width", self.max_width, low=0.0, high=100.0, low_inclusive=False)
        check_number(name, "jump", self.jump, low=0.0, high=100.0, low_inclusive=False)
        check_number(name, "jump_fraction", self.jump_fraction, low=0.0, high=10.0)


def small_object_beams(
    ranges: ArrayLike, lidar: LidarConfig, rule: SmallObjectRule = SmallObjectRule()
) -> BoolArray:
    """Mask of the beams that hit a small foreground object (see the module docstring).

    Args:
        ranges: ``(N, num_beams)`` or ``(num_beams,)`` ranges in metres, ``0.0`` = no return.
        lidar: the sensor (beam angles, mount, range limit, whether it covers the full circle).
        rule: what counts as small.

    Returns:
        bool array of ``ranges``' shape; invalid beams are never marked. Segments are found on
        the scan with invalid beams filled from their neighbours (so a dropped beam does not
        split a pole); at the ends of a partial field of view a segment has one neighbour
        only and is small only if that side is farther and the other end is the scan's edge.
    """
    r = np.asarray(ranges, dtype=np.float64)
    single = r.ndim == 1
    scans = np.atleast_2d(r)
    if scans.ndim != 2 or scans.shape[1] != lidar.num_beams:
        raise ValueError(
            f"small_object_beams takes (N, {lidar.num_beams}) ranges for this sensor, got {r.shape}"
        )
    valid = np.isfinite(scans) & (scans > 0.0) & (scans <= lidar.max_range)
    filled = fill_invalid_ranges(scans, lidar).astype(np.float64)
    points, _ = scan_end_points(filled, lidar)
    n, beams = filled.shape
    # cut[i, j]: a segment ends after beam j (between j and j + 1, wrapping for a full circle).
    gap = np.linalg.norm(np.roll(points, -1, axis=1) - points, axis=2)
    nearer = np.minimum(filled, np.roll(filled, -1, axis=1))
    cut = gap > np.maximum(rule.jump, rule.jump_fraction * nearer)
    if not lidar.full_circle:
        cut[:, -1] = True  # the field of view's end closes the last segment
    # Rotate each full-circle scan so that it starts right after its first cut: no segment
    # wraps around (a partial field of view never wraps: its last beam closes a segment).
    has_cut = cut.any(axis=1)
    shift = np.where(has_cut, np.argmax(cut, axis=1) + 1, 0) % beams
    if not lidar.full_circle:
        shift[:] = 0
    order = (np.arange(beams)[None, :] + shift[:, None]) % beams
    rows = np.arange(n)[:, None]
    cut_r, range_r, points_r = cut[rows, order], filled[rows, order], points[rows, order]
    # Segment ids along each rotated scan (a cut after beam j starts a new segment at j + 1).
    segment = np.concatenate([np.zeros((n, 1), int), np.cumsum(cut_r[:, :-1], axis=1)], axis=1)
    flat = segment + (np.arange(n) * beams)[:, None]  # unique over the batch, non-decreasing
    starts = np.flatnonzero(np.r_[True, np.diff(flat.ravel()) != 0])
    ends = np.r_[starts[1:], flat.size] - 1
    flat_range, flat_points = range_r.ravel(), points_r.reshape(-1, 2)
    widest = np.linalg.norm(flat_points[ends] - flat_points[starts], axis=1)
    farthest_inside = np.maximum.reduceat(flat_range, starts)
    scan_of = starts // beams
    first_in_scan, last_in_scan = starts % beams == 0, ends % beams == beams - 1
    # The neighbours outside a segment; in a rotated full-circle scan they wrap within the scan.
    before = np.where(first_in_scan, scan_of * beams + beams - 1, starts - 1)
    after = np.where(last_in_scan, scan_of * beams, ends + 1)
    edge_before = first_in_scan & (not lidar.full_circle)
    edge_after = last_in_scan & (not lidar.full_circle)
    farther_before = edge_before | (flat_range[before] > farthest_inside)
    farther_after = edge_after | (flat_range[after] > farthest_inside)
    one_segment = ~has_cut[scan_of] & lidar.full_circle  # the whole scan is one: not small
    small = (widest < rule.max_width) & farther_before & farther_after & ~one_segment
    small &= ~(edge_before & edge_after)
    marked_r = np.repeat(small, ends - starts + 1).reshape(n, beams)
    marked = np.empty_like(marked_r)
    marked[rows, order] = marked_r
    marked &= valid
    return marked[0] if single else marked


def small_object_weights(
    ranges: ArrayLike,
    lidar: LidarConfig,
    weight: float,
    rule: SmallObjectRule = SmallObjectRule(),
) -> NDArray[np.float32]:
    """Per-beam likelihood weights: ``weight`` on small-object beams, 1 elsewhere (float32)."""
    check_number("small_object_weights", "weight", weight, low=0.0, high=1e6)
    mask = small_object_beams(ranges, lidar, rule)
    return np.where(mask, np.float32(weight), np.float32(1.0))


__all__ = ["SmallObjectRule", "small_object_beams", "small_object_weights"]
