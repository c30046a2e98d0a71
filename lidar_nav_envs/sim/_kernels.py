"""Compiled exact ray casting for the analytic backend (needs numba: the ``[fast]`` extra).

The arithmetic mirrors :func:`lidar_nav_envs.geometry.ray_cast` step by step, so both agree to
rounding; ties between primitives go to the lower index in both.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, inline="always")
def _slab(origin, direction, half):
    """Interval of t where ``|origin + t * direction| <= half``; empty (inf, -inf) if none."""
    if direction != 0.0:
        inverse = 1.0 / direction
        t_a = (-half - origin) * inverse
        t_b = (half - origin) * inverse
        return min(t_a, t_b), max(t_a, t_b)
    if abs(origin) <= half:
        return -math.inf, math.inf
    return math.inf, -math.inf


@numba.njit(cache=True, nogil=True)
def cast_rays(ox, oy, directions, boxes, box_cos, box_sin, circles, max_distance, out_d, out_i):
    """Fill ``out_d``/``out_i`` with the first hit of each ray from ``(ox, oy)``.

    ``boxes`` is ``(N, 5)`` as in :mod:`lidar_nav_envs.geometry` with precomputed ``box_cos`` and
    ``box_sin`` of the yaw; misses give ``inf`` and ``-1``.
    """
    num_boxes = boxes.shape[0]
    for k in range(directions.shape[0]):
        dx = directions[k, 0]
        dy = directions[k, 1]
        best = math.inf
        best_index = -1
        for j in range(num_boxes):
            c = box_cos[j]
            s = box_sin[j]
            rel_x = ox - boxes[j, 0]
            rel_y = oy - boxes[j, 1]
            lx = rel_x * c + rel_y * s
            ly = -rel_x * s + rel_y * c
            ldx = dx * c + dy * s
            ldy = -dx * s + dy * c
            low_x, high_x = _slab(lx, ldx, boxes[j, 2])
            low_y, high_y = _slab(ly, ldy, boxes[j, 3])
            t_enter = max(low_x, low_y)
            t_exit = min(high_x, high_y)
            if t_exit >= t_enter and t_exit >= 0.0:
                t = max(t_enter, 0.0)
                if t < best:
                    best = t
                    best_index = j
        for j in range(circles.shape[0]):
            rel_x = ox - circles[j, 0]
            rel_y = oy - circles[j, 1]
            b = rel_x * dx + rel_y * dy
            c = rel_x * rel_x + rel_y * rel_y - circles[j, 2] * circles[j, 2]
            disc = b * b - c
            if disc < 0.0:
                continue
            root = math.sqrt(disc)
            if -b + root < 0.0:
                continue
            t = max(-b - root, 0.0)
            if t < best:
                best = t
                best_index = num_boxes + j
        if best > max_distance:
            out_d[k] = math.inf
            out_i[k] = -1
        else:
            out_d[k] = best
            out_i[k] = best_index


def warm_up() -> None:
    """Compile (or load from the on-disk cache) the kernels."""
    d = np.empty(1)
    i = np.empty(1, dtype=np.int64)
    cast_rays(
        0.0,
        0.0,
        np.array([[1.0, 0.0]]),
        np.array([[2.0, 0.0, 0.5, 0.5, 0.0]]),
        np.ones(1),
        np.zeros(1),
        np.array([[0.0, 3.0, 0.5]]),
        10.0,
        d,
        i,
    )
