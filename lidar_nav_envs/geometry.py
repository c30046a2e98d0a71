"""Exact 2D geometry: primitives, frames, ray casting and configuration-space inflation.

One module past 500 lines on purpose: every function reads the one :class:`Primitives`
layout, and the compiled kernels mirror these references one to one.

Everything here is plain numpy and knows nothing of simulators, tasks or torch.

Frames and units
----------------
All lengths are metres and all angles radians. The *world frame* is a right-handed 2D frame;
angles run counter-clockwise from its +x axis. A *pose* is ``(x, y, yaw)`` in the world frame.
The *robot frame* has its origin at the robot centre, +x pointing forward (along ``yaw``) and +y
to the robot's left.

Primitives
----------
A :class:`Primitives` holds two kinds of solid, convex obstacles, extruded vertically in 3D:

- ``boxes``: float64 array ``(N, 5)`` of ``centre_x, centre_y, half_length, half_width, yaw``;
  ``half_length`` is measured along the box's own x axis (rotated by ``yaw``).
- ``circles``: float64 array ``(M, 3)`` of ``centre_x, centre_y, radius``.

A *primitive index* numbers the boxes first (``0 .. N-1``), then the circles (``N .. N+M-1``).
:data:`NO_HIT` (-1) means that a ray hit nothing.

Configuration space
-------------------
A disc robot of radius ``r`` moving along a straight segment collides first where the segment
(its centre's path) first enters an obstacle *inflated* by ``r`` (the obstacle's Minkowski sum
with the disc). :func:`inflate` builds that inflated set exactly from the same two primitive
kinds: a box grows into two boxes (lengthened and widened by the margin) and four corner circles;
a circle grows by the margin. The straight-path check is then a single ray cast in the inflated
set, which every lidar backend can already do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lidar_nav_envs._optional import compiled_kernels

NO_HIT = -1
"""Primitive index reported for a ray that hits nothing within its maximum distance."""

BOX_COLUMNS = 5
CIRCLE_COLUMNS = 3

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _readonly_float_array(values: ArrayLike, columns: int, name: str) -> FloatArray:
    array = np.array(values, dtype=np.float64, copy=True)
    if array.size == 0:
        array = array.reshape(0, columns)
    if array.ndim != 2 or array.shape[1] != columns:
        raise ValueError(f"{name} must have shape (n, {columns}), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite")
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Primitives:
    """A set of solid boxes and circles in the world frame (see the module docstring).

    Arrays are copied, checked and made read-only on construction; what this module derives
    from checked primitives (:meth:`subset`, :func:`inflate`) skips the copy and the checks.
    """

    boxes: FloatArray
    circles: FloatArray

    def __post_init__(self) -> None:
        boxes = _readonly_float_array(self.boxes, BOX_COLUMNS, "boxes")
        circles = _readonly_float_array(self.circles, CIRCLE_COLUMNS, "circles")
        if (boxes[:, 2:4] <= 0).any():
            raise ValueError("box half extents must be positive")
        if (circles[:, 2] <= 0).any():
            raise ValueError("circle radii must be positive")
        object.__setattr__(self, "boxes", boxes)
        object.__setattr__(self, "circles", circles)

    @classmethod
    def _derived(cls, boxes: FloatArray, circles: FloatArray) -> Primitives:
        """Primitives from new float64 ``(N, 5)`` and ``(M, 3)`` arrays that this module
        computed from checked primitives (finite, positive extents, referenced nowhere else):
        made read-only, neither copied nor checked again."""
        primitives = object.__new__(cls)
        boxes.setflags(write=False)
        circles.setflags(write=False)
        object.__setattr__(primitives, "boxes", boxes)
        object.__setattr__(primitives, "circles", circles)
        return primitives

    @property
    def num_boxes(self) -> int:
        return int(self.boxes.shape[0])

    @property
    def num_circles(self) -> int:
        return int(self.circles.shape[0])

    def __len__(self) -> int:
        return self.num_boxes + self.num_circles

    def centre(self, index: int) -> FloatArray:
        """Centre ``(x, y)`` of the primitive with the given primitive index."""
        if index < self.num_boxes:
            return self.boxes[index, :2].copy()
        return self.circles[index - self.num_boxes, :2].copy()

    def subset(self, indices: ArrayLike) -> Primitives:
        """The primitives with the given primitive indices (boxes first, as always)."""
        indices = np.asarray(indices, dtype=np.int64).ravel()
        boxes = indices[indices < self.num_boxes]
        circles = indices[indices >= self.num_boxes] - self.num_boxes
        return Primitives._derived(self.boxes[boxes], self.circles[circles])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Primitives):
            return NotImplemented
        return np.array_equal(self.boxes, other.boxes) and np.array_equal(
            self.circles, other.circles
        )

    __hash__ = None  # type: ignore[assignment]


def box_corners(boxes: FloatArray) -> FloatArray:
    """Corners of each box, shape ``(N, 4, 2)``, counter-clockwise from the (-x, -y) corner."""
    signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    local = signs[None, :, :] * boxes[:, None, 2:4]
    cos, sin = np.cos(boxes[:, 4])[:, None], np.sin(boxes[:, 4])[:, None]
    x = boxes[:, None, 0] + cos * local[..., 0] - sin * local[..., 1]
    y = boxes[:, None, 1] + sin * local[..., 0] + cos * local[..., 1]
    return np.stack([x, y], axis=-1)


def rotate(vectors: FloatArray, yaw: float) -> FloatArray:
    """Rotate 2D vectors (``(..., 2)``) counter-clockwise by ``yaw``."""
    cos, sin = math.cos(yaw), math.sin(yaw)
    return np.asarray(vectors, dtype=np.float64) @ np.array([[cos, sin], [-sin, cos]])


def to_robot_frame(pose: ArrayLike, points: ArrayLike) -> FloatArray:
    """World-frame points ``(..., 2)`` expressed in the robot frame of ``pose = (x, y, yaw)``."""
    pose = np.asarray(pose, dtype=np.float64)
    rel = np.asarray(points, dtype=np.float64) - pose[:2]
    return rotate(rel, -pose[2])


def to_world_frame(pose: ArrayLike, points: ArrayLike) -> FloatArray:
    """Robot-frame points ``(..., 2)`` of ``pose = (x, y, yaw)`` expressed in the world frame."""
    pose = np.asarray(pose, dtype=np.float64)
    return rotate(np.asarray(points, dtype=np.float64), pose[2]) + pose[:2]


def wrap_angle(angle: float) -> float:
    """Angle wrapped into ``[-pi, pi)``."""
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def _box_local(points: FloatArray, boxes: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Points ``(P, 2)`` in each box's frame: x and y arrays of shape ``(P, N)``."""
    rel_x = points[:, None, 0] - boxes[None, :, 0]
    rel_y = points[:, None, 1] - boxes[None, :, 1]
    cos, sin = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
    return rel_x * cos + rel_y * sin, -rel_x * sin + rel_y * cos


def _box_signed_distances(points: FloatArray, boxes: FloatArray) -> FloatArray:
    local_x, local_y = _box_local(points, boxes)
    qx = np.abs(local_x) - boxes[None, :, 2]
    qy = np.abs(local_y) - boxes[None, :, 3]
    outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
    return outside + np.minimum(np.maximum(qx, qy), 0.0)


def _circle_signed_distances(points: FloatArray, circles: FloatArray) -> FloatArray:
    return (
        np.hypot(points[:, None, 0] - circles[None, :, 0], points[:, None, 1] - circles[None, :, 1])
        - circles[None, :, 2]
    )


def signed_distances(points: ArrayLike, primitives: Primitives) -> FloatArray:
    """Signed distance from each point to each primitive's surface, shape ``(P, N + M)``.

    Positive outside, zero on the surface, negative inside (metres).
    """
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    return np.concatenate(
        [
            _box_signed_distances(pts, primitives.boxes),
            _circle_signed_distances(pts, primitives.circles),
        ],
        axis=1,
    )


def clearance(points: ArrayLike, primitives: Primitives) -> FloatArray:
    """Signed distance from each point to the nearest primitive, shape ``(P,)``; ``inf`` if none."""
    return clearance_arrays(points, primitives.boxes, primitives.circles)


def point_clearance(point: ArrayLike, boxes: FloatArray, circles: FloatArray) -> float:
    """:func:`clearance_arrays` of one point (compiled where numba is installed)."""
    kernels = compiled_kernels()
    if kernels is not None:
        return float(kernels.point_clearance(float(point[0]), float(point[1]), boxes, circles))
    return float(clearance_arrays(point, boxes, circles)[0])


def clearance_arrays(points: ArrayLike, boxes: FloatArray, circles: FloatArray) -> FloatArray:
    """:func:`clearance` on raw ``(N, 5)`` box and ``(M, 3)`` circle arrays (unchecked)."""
    pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
    out = np.full(pts.shape[0], np.inf)
    if len(boxes):
        out = np.minimum(out, _box_signed_distances(pts, boxes).min(axis=1))
    if len(circles):
        out = np.minimum(out, _circle_signed_distances(pts, circles).min(axis=1))
    return out


def signed_distance_to(point: FloatArray, primitives: Primitives, index: int) -> float:
    """Signed distance (metres) from one point ``(x, y)`` to one primitive's surface.

    Lengths are ``sqrt(a * a + b * b)`` (not ``math.hypot``), so that compiled code computes
    the same bits (the vector env's info)."""
    x, y = float(point[0]), float(point[1])
    if index < primitives.num_boxes:
        cx, cy, hx, hy, yaw = primitives.boxes[index]
        cos, sin = math.cos(yaw), math.sin(yaw)
        qx = abs((x - cx) * cos + (y - cy) * sin) - hx
        qy = abs(-(x - cx) * sin + (y - cy) * cos) - hy
        ox, oy = max(qx, 0.0), max(qy, 0.0)
        return math.sqrt(ox * ox + oy * oy) + min(max(qx, qy), 0.0)
    cx, cy, radius = primitives.circles[index - primitives.num_boxes]
    return math.sqrt((x - cx) * (x - cx) + (y - cy) * (y - cy)) - radius


@dataclass(frozen=True)
class Grid:
    """A regular grid of square cells over ``[x_min, x_min + nx*cell] x [y_min, ...]``.

    Cell ``(i, j)`` has its centre at ``(x_min + (i + 0.5) * cell, y_min + (j + 0.5) * cell)``.
    """

    x_min: float
    y_min: float
    cell: float
    nx: int
    ny: int

    @classmethod
    def covering(cls, bounds: tuple[float, float, float, float], cell: float) -> Grid:
        x_min, y_min, x_max, y_max = bounds
        return cls(
            x_min,
            y_min,
            cell,
            max(1, math.ceil((x_max - x_min) / cell - 1e-9)),
            max(1, math.ceil((y_max - y_min) / cell - 1e-9)),
        )

    def centres(self, mask: NDArray[np.bool_] | None = None) -> FloatArray:
        """Cell centres in row-major ``(i, j)`` order: all ``(nx * ny, 2)``, or those of the
        cells where the ``(nx, ny)`` ``mask`` is True."""
        if mask is None:
            return self.centres_at(np.arange(self.nx * self.ny))
        return self.centres_at(np.flatnonzero(mask))

    def centres_at(self, cells: IntArray) -> FloatArray:
        """Centres ``(K, 2)`` of the cells with row-major flat indices ``cells``
        (``i * ny + j``)."""
        i, j = np.divmod(cells, self.ny)
        return np.column_stack(
            [self.x_min + (i + 0.5) * self.cell, self.y_min + (j + 0.5) * self.cell]
        )


def within_distance(grid: Grid, primitives: Primitives, distance: float) -> NDArray[np.bool_]:
    """``(nx, ny)`` mask of cells whose centre lies within ``distance`` of any primitive.

    Each primitive only visits the cells of its bounding box grown by ``distance``, so the cost
    grows with the primitives' areas rather than with cells x primitives (compiled with numba
    where installed; the two agree up to rounding for centres exactly at ``distance``).
    """
    mask = np.zeros((grid.nx, grid.ny), dtype=bool)
    kernels = compiled_kernels()
    if kernels is not None:
        boxes = primitives.boxes
        kernels.mark_within(
            grid.x_min,
            grid.y_min,
            grid.cell,
            boxes,
            np.cos(boxes[:, 4]),
            np.sin(boxes[:, 4]),
            primitives.circles,
            float(distance),
            mask,
        )
        return mask
    h = grid.cell
    for index in range(len(primitives)):
        if index < primitives.num_boxes:
            cx, cy, hx, hy, yaw = primitives.boxes[index]
            c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
            reach_x = hx * c + hy * s + distance  # the rotated box's bounding box, grown
            reach_y = hx * s + hy * c + distance
        else:
            cx, cy, radius = primitives.circles[index - primitives.num_boxes]
            reach_x = reach_y = radius + distance
        i0 = max(0, math.floor((cx - reach_x - grid.x_min) / h))
        i1 = min(grid.nx, math.ceil((cx + reach_x - grid.x_min) / h) + 1)
        j0 = max(0, math.floor((cy - reach_y - grid.y_min) / h))
        j1 = min(grid.ny, math.ceil((cy + reach_y - grid.y_min) / h) + 1)
        if i0 >= i1 or j0 >= j1:
            continue
        xs = grid.x_min + (np.arange(i0, i1) + 0.5) * h
        ys = grid.y_min + (np.arange(j0, j1) + 0.5) * h
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        window = np.column_stack([gx.ravel(), gy.ravel()])
        if index < primitives.num_boxes:
            sd = _box_signed_distances(window, primitives.boxes[index : index + 1])
        else:
            k = index - primitives.num_boxes
            sd = _circle_signed_distances(window, primitives.circles[k : k + 1])
        near = sd[:, 0] < distance
        mask[i0:i1, j0:j1] |= near.reshape(i1 - i0, j1 - j0)
    return mask


def connected_cells(free: NDArray[np.bool_], seeds: NDArray[np.bool_]) -> IntArray:
    """Row-major flat indices (ascending) of the cells of :func:`connected_to`: a flood fill
    compiled with numba where installed (the same cells)."""
    kernels = compiled_kernels()
    if kernels is None:
        return np.flatnonzero(connected_to(free, seeds))
    out = np.empty(free.size, dtype=np.int64)
    count = kernels.flood_fill(np.ascontiguousarray(free), np.ascontiguousarray(seeds), out)
    return out[:count]


def connected_to(free: NDArray[np.bool_], seeds: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Cells of ``free`` joined to a seed cell through 4-connected free cells (2D masks)."""
    seeds = seeds & free
    try:
        from scipy import ndimage
    except ImportError:
        reached = seeds.copy()
        while True:  # grow one cell per pass until nothing changes
            grown = reached.copy()
            grown[1:] |= reached[:-1]
            grown[:-1] |= reached[1:]
            grown[:, 1:] |= reached[:, :-1]
            grown[:, :-1] |= reached[:, 1:]
            grown &= free
            if np.array_equal(grown, reached):
                return reached
            reached = grown
    labels, count = ndimage.label(free)
    keep = np.zeros(count + 1, dtype=bool)
    keep[labels[seeds]] = True
    keep[0] = False  # label 0: the cells that are not free
    return keep[labels]


def _slab(origin: FloatArray, direction: FloatArray, half: FloatArray) -> tuple[FloatArray, ...]:
    """Parameter interval where ``|origin + t * direction| <= half`` (element-wise)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = 1.0 / direction
        t_a = (-half - origin) * inverse
        t_b = (half - origin) * inverse
    low, high = np.minimum(t_a, t_b), np.maximum(t_a, t_b)
    parallel = direction == 0.0
    inside = np.abs(origin) <= half
    low = np.where(parallel, np.where(inside, -np.inf, np.inf), low)
    high = np.where(parallel, np.where(inside, np.inf, -np.inf), high)
    return low, high


def ray_cast(
    origins: ArrayLike,
    directions: ArrayLike,
    primitives: Primitives,
    max_distance: float,
) -> tuple[FloatArray, IntArray]:
    """Exact first hit of rays against primitives (pure numpy reference implementation).

    Args:
        origins: ray origins ``(2,)`` (shared) or ``(R, 2)``, world frame, metres.
        directions: unit direction vectors ``(R, 2)``, world frame.
        primitives: the obstacles.
        max_distance: rays are cast up to this distance (metres).

    Returns:
        ``(distance, index)``: distance to the first hit along each ray, ``inf`` where nothing
        is hit within ``max_distance`` (a ray starting inside a primitive hits it at 0); and the
        primitive index of the hit, :data:`NO_HIT` where none.
    """
    dirs = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    orig = np.broadcast_to(np.asarray(origins, dtype=np.float64), dirs.shape)
    boxes, circles = primitives.boxes, primitives.circles
    num_rays = dirs.shape[0]

    # Boxes: slab test in each box's own frame.
    local_x, local_y = _box_local(orig, boxes)
    cos, sin = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
    dir_x = dirs[:, None, 0] * cos + dirs[:, None, 1] * sin
    dir_y = -dirs[:, None, 0] * sin + dirs[:, None, 1] * cos
    low_x, high_x = _slab(local_x, dir_x, boxes[None, :, 2])
    low_y, high_y = _slab(local_y, dir_y, boxes[None, :, 3])
    t_enter = np.maximum(low_x, low_y)
    t_exit = np.minimum(high_x, high_y)
    box_hit = (t_exit >= t_enter) & (t_exit >= 0.0)
    box_t = np.where(box_hit, np.maximum(t_enter, 0.0), np.inf)

    # Circles: smaller root of |o + t d - c|^2 = r^2 (d is a unit vector).
    rel_x = orig[:, None, 0] - circles[None, :, 0]
    rel_y = orig[:, None, 1] - circles[None, :, 1]
    b = rel_x * dirs[:, None, 0] + rel_y * dirs[:, None, 1]
    c = rel_x**2 + rel_y**2 - circles[None, :, 2] ** 2
    disc = b * b - c
    root = np.sqrt(np.maximum(disc, 0.0))
    near, far = -b - root, -b + root
    circle_hit = (disc >= 0.0) & (far >= 0.0)
    circle_t = np.where(circle_hit, np.maximum(near, 0.0), np.inf)

    all_t = np.concatenate([box_t, circle_t], axis=1)
    if all_t.shape[1] == 0:
        return np.full(num_rays, np.inf), np.full(num_rays, NO_HIT, dtype=np.int64)
    index = np.argmin(all_t, axis=1)
    distance = all_t[np.arange(num_rays), index]
    miss = distance > max_distance
    distance = np.where(miss, np.inf, distance)
    index = np.where(miss, NO_HIT, index).astype(np.int64)
    return distance, index


def first_hits(
    origin: ArrayLike, directions: ArrayLike, primitives: Primitives, max_distance: float
) -> tuple[FloatArray, IntArray]:
    """:func:`ray_cast` of rays from one ``origin`` ``(2,)`` along ``directions`` ``(R, 2)``
    (world frame), compiled with numba where installed (the same hits; the distances agree with
    :func:`ray_cast`'s within 1e-12 m)."""
    kernels = compiled_kernels()
    if kernels is None:
        return ray_cast(origin, directions, primitives, max_distance)
    rays = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 2)
    boxes = primitives.boxes
    distances, indices = np.empty(len(rays)), np.empty(len(rays), dtype=np.int64)
    kernels.cast_rays(
        float(origin[0]), float(origin[1]), rays, boxes, np.cos(boxes[:, 4]),
        np.sin(boxes[:, 4]), primitives.circles, float(max_distance), distances, indices,
    )  # fmt: skip
    return distances, indices


@dataclass(frozen=True, eq=False)
class InflatedPrimitives:
    """Primitives grown by per-primitive margins, remembering where each piece came from.

    Attributes:
        primitives: the inflated pieces.
        source: for each piece (primitive index order), the primitive index it was grown from.
    """

    primitives: Primitives
    source: IntArray


def inflate(primitives: Primitives, margins: ArrayLike) -> InflatedPrimitives:
    """Minkowski sum of each primitive with a disc of its margin, built from boxes and circles.

    Args:
        primitives: the obstacles.
        margins: one non-negative margin per primitive (metres), or a scalar for all.

    A box with margin ``m > 0`` becomes a box lengthened by ``m`` at both ends, a box widened by
    ``m`` on both sides and four circles of radius ``m`` at its corners: their union is exactly
    the rounded box. A circle's radius grows by ``m``. The pieces come in this order: the
    lengthened boxes, the widened ones, the corner circles (four per grown box, in
    :func:`box_corners` order), the grown circles. Compiled with numba where installed (the
    same numbers).
    """
    n = len(primitives)
    margins = np.asarray(margins, dtype=np.float64)
    if margins.shape != (n,):
        margins = np.broadcast_to(margins, (n,)).copy()
    if not (np.isfinite(margins).all() and (margins >= 0).all()):
        raise ValueError("margins must be finite and non-negative")
    boxes, circles = primitives.boxes, primitives.circles
    grown = np.flatnonzero(margins[: len(boxes)] > 0)
    out_boxes = np.empty((len(boxes) + len(grown), BOX_COLUMNS))
    out_circles = np.empty((4 * len(grown) + len(circles), CIRCLE_COLUMNS))
    source = np.empty(len(out_boxes) + len(out_circles), dtype=np.int64)
    kernels = compiled_kernels()
    if kernels is not None:
        cos, sin = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
        kernels.inflate_into(
            boxes, cos, sin, circles, margins, grown, out_boxes, out_circles, source
        )
    else:
        _inflate_into(boxes, circles, margins, grown, out_boxes, out_circles, source)
    return InflatedPrimitives(primitives=Primitives._derived(out_boxes, out_circles), source=source)


def _inflate_into(
    boxes: FloatArray,
    circles: FloatArray,
    margins: FloatArray,
    grown: IntArray,
    out_boxes: FloatArray,
    out_circles: FloatArray,
    source: IntArray,
) -> None:
    """:func:`inflate`'s pieces written into the output arrays (the numpy reference of
    ``_compiled.inflate_into``); ``grown`` indexes the boxes with a positive margin."""
    n_boxes, n_corners = len(boxes), 4 * len(grown)
    box_margin = margins[:n_boxes]
    out_boxes[:n_boxes] = boxes
    out_boxes[:n_boxes, 2] += box_margin
    out_boxes[n_boxes:] = boxes[grown]
    out_boxes[n_boxes:, 3] += box_margin[grown]
    out_circles[:n_corners, :2] = box_corners(boxes[grown]).reshape(-1, 2)
    out_circles[:n_corners, 2] = np.repeat(box_margin[grown], 4)
    out_circles[n_corners:] = circles
    out_circles[n_corners:, 2] += margins[n_boxes:]
    first_circle = len(out_boxes)
    source[:n_boxes] = np.arange(n_boxes)
    source[n_boxes:first_circle] = grown
    source[first_circle : first_circle + n_corners] = np.repeat(grown, 4)
    source[first_circle + n_corners :] = n_boxes + np.arange(len(circles))
