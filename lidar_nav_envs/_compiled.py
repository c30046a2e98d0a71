"""Optional numba kernels (the ``[fast]`` extra); each mirrors a pure-numpy reference.

One module past 500 lines on purpose: numba is imported here and nowhere else, and the
kernels share their inline helpers (slabs, box distances), so they stay together.

- :func:`cast_rays` and :func:`cast_fan` mirror :func:`lidar_nav_envs.geometry.ray_cast`
  (same arithmetic per ray and primitive, ties to the lower primitive index);
- :func:`draw_pixels` mirrors the pixel step of
  :func:`lidar_nav_envs.preprocessing.occupancy_images`;
- :func:`point_clearance` mirrors :func:`lidar_nav_envs.geometry.clearance` for one point;
- :func:`inflate_into` mirrors :func:`lidar_nav_envs.geometry.inflate`;
- :func:`flood_fill` mirrors :func:`lidar_nav_envs.geometry.connected_to` (as flat indices);
- :func:`first_start_candidate` mirrors the candidate check of
  :func:`lidar_nav_envs.task.sample_start_pose`; it and :func:`inflate_into` run for many rooms
  in :func:`first_start_candidates` and :func:`inflate_rooms` (the native vector env's resets);
- :func:`mark_within` mirrors :func:`lidar_nav_envs.geometry.within_distance`;
- :func:`mark_beams` samples beams into an occupancy grid for
  :func:`lidar_nav_envs.occupancy_map.build_map`;
- :func:`noisy_ranges` mirrors :meth:`lidar_nav_envs.sensor.LidarConfig.noisy_ranges`;
- :func:`fill_interpolate` mirrors :func:`lidar_nav_envs.preprocessing.fill_invalid_ranges`;
- :func:`move_robots`, :func:`cast_fans` and :func:`target_geometry` step many robots at once
  for :class:`lidar_nav_envs.envs.LidarNavVectorEnv`, mirroring the single env bit for bit
  (``LidarNavEnv._move`` with :func:`lidar_nav_envs.task.resolve_path`, its scan, and its
  ``target_relative`` and ``target_gap`` info).

Importing this module imports numba; callers import it lazily and fall back to numpy.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _slab(origin, direction, half):
    """Interval of t where ``|origin + t * direction| <= half``; empty (inf, -inf) if none.

    Selects instead of branches (so loops over beams vectorise); a zero ``direction`` gives
    the whole line or nothing (its ``1 / 0`` is computed, with numpy's error model, and not used).
    """
    inverse = 1.0 / direction
    t_a = (-half - origin) * inverse
    t_b = (half - origin) * inverse
    low = t_a if t_a < t_b else t_b
    high = t_b if t_a < t_b else t_a
    inside = abs(origin) <= half
    parallel = direction == 0.0
    low = (-math.inf if inside else math.inf) if parallel else low
    high = (math.inf if inside else -math.inf) if parallel else high
    return low, high


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _box_distance(origin_x, origin_y, half_x, half_y, c, s, dx, dy):
    """Distance along the world-frame unit vector ``(dx, dy)`` from a point at ``(origin_x,
    origin_y)`` in a box's frame (yaw cosine ``c``, sine ``s``) to the box of half extents
    ``half_x, half_y``; ``inf`` for a miss, 0 from inside. Selects, no branches (vectorises)."""
    low_x, high_x = _slab(origin_x, dx * c + dy * s, half_x)
    low_y, high_y = _slab(origin_y, -dx * s + dy * c, half_y)
    t_enter = low_x if low_x > low_y else low_y
    t_exit = high_x if high_x < high_y else high_y
    hit = (t_exit >= t_enter) & (t_exit >= 0.0)
    return (t_enter if t_enter > 0.0 else 0.0) if hit else math.inf


@numba.njit(cache=True, nogil=True, inline="always")
def _circle_distance(rel_x, rel_y, c, dx, dy):
    """Distance along the unit vector ``(dx, dy)`` from ``(rel_x, rel_y)`` relative to a
    circle's centre to the circle (``c`` = squared distance minus squared radius); ``inf`` for
    a miss, 0 from inside. Selects, no branches (vectorises)."""
    b = rel_x * dx + rel_y * dy
    disc = b * b - c
    root = math.sqrt(disc if disc > 0.0 else 0.0)
    hit = (disc >= 0.0) & (-b + root >= 0.0)
    near = -b - root
    return (near if near > 0.0 else 0.0) if hit else math.inf


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _box_frame(ox, oy, boxes, box_cos, box_sin, j):
    """The point ``(ox, oy)`` in box ``j``'s frame, its half extents and yaw cosine and sine."""
    c = box_cos[j]
    s = box_sin[j]
    rel_x = ox - boxes[j, 0]
    rel_y = oy - boxes[j, 1]
    return rel_x * c + rel_y * s, -rel_x * s + rel_y * c, boxes[j, 2], boxes[j, 3], c, s


@numba.njit(cache=True, nogil=True, inline="always")
def _circle_frame(ox, oy, circles, j):
    """The point ``(ox, oy)`` relative to circle ``j``'s centre and its ``c`` term."""
    rel_x = ox - circles[j, 0]
    rel_y = oy - circles[j, 1]
    return rel_x, rel_y, rel_x * rel_x + rel_y * rel_y - circles[j, 2] * circles[j, 2]


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _hit_box(ox, oy, dx, dy, boxes, box_cos, box_sin, j):
    origin_x, origin_y, half_x, half_y, c, s = _box_frame(ox, oy, boxes, box_cos, box_sin, j)
    return _box_distance(origin_x, origin_y, half_x, half_y, c, s, dx, dy)


@numba.njit(cache=True, nogil=True, inline="always")
def _hit_circle(ox, oy, dx, dy, circles, j):
    rel_x, rel_y, c = _circle_frame(ox, oy, circles, j)
    return _circle_distance(rel_x, rel_y, c, dx, dy)


@numba.njit(cache=True, nogil=True)
def _finish(out_d, out_i, max_distance):
    for k in range(out_d.shape[0]):
        if out_d[k] > max_distance:
            out_d[k] = math.inf
            out_i[k] = -1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def cast_rays(ox, oy, directions, boxes, box_cos, box_sin, circles, max_distance, out_d, out_i):
    """First hit of each ray ``(ox, oy) + t * directions[k]`` (world frame), brute force.

    ``boxes`` is ``(N, 5)`` as in :mod:`lidar_nav_envs.geometry` with precomputed ``box_cos``
    and ``box_sin`` of the yaw; misses give ``inf`` and ``-1``.
    """
    num_boxes = boxes.shape[0]
    for k in range(directions.shape[0]):
        dx = directions[k, 0]
        dy = directions[k, 1]
        best = math.inf
        best_index = -1
        for j in range(num_boxes):
            t = _hit_box(ox, oy, dx, dy, boxes, box_cos, box_sin, j)
            if t < best:
                best = t
                best_index = j
        for j in range(circles.shape[0]):
            t = _hit_circle(ox, oy, dx, dy, circles, j)
            if t < best:
                best = t
                best_index = num_boxes + j
        out_d[k] = best
        out_i[k] = best_index
    _finish(out_d, out_i, max_distance)


@numba.njit(cache=True, nogil=True, inline="always")
def _wrap(angle):
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _box_span(ox, oy, world_x, world_y, boxes, box_cos, box_sin, j, low_k, high_k, out_t):
    """:func:`_hit_box` for the beams ``low_k..high_k`` (world-frame unit vectors ``world_x``,
    ``world_y``) into ``out_t[0:]``, in one loop that vectorises (the same values)."""
    origin_x, origin_y, half_x, half_y, c, s = _box_frame(ox, oy, boxes, box_cos, box_sin, j)
    wx = world_x[low_k : high_k + 1]
    wy = world_y[low_k : high_k + 1]
    for q in range(high_k - low_k + 1):
        out_t[q] = _box_distance(origin_x, origin_y, half_x, half_y, c, s, wx[q], wy[q])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _circle_span(ox, oy, world_x, world_y, circles, m, low_k, high_k, out_t):
    """:func:`_hit_circle` for the beams ``low_k..high_k`` into ``out_t[0:]``, as
    :func:`_box_span` (the same values)."""
    rel_x, rel_y, c = _circle_frame(ox, oy, circles, m)
    wx = world_x[low_k : high_k + 1]
    wy = world_y[low_k : high_k + 1]
    for q in range(high_k - low_k + 1):
        out_t[q] = _circle_distance(rel_x, rel_y, c, wx[q], wy[q])


@numba.njit(cache=True, nogil=True)
def _keep_nearer(t, low_k, high_k, j, out_d, out_i):
    """Beams ``low_k..high_k`` take distance ``t[k - low_k]`` and primitive ``j`` where nearer
    (ties keep the lower index, which came first)."""
    d = out_d[low_k : high_k + 1]
    index = out_i[low_k : high_k + 1]
    for q in range(high_k - low_k + 1):
        nearer = t[q] < d[q]
        d[q] = t[q] if nearer else d[q]
        index[q] = j if nearer else index[q]


@numba.njit(cache=True, nogil=True)
def cast_fan(
    ox,
    oy,
    yaw,
    beam_directions,
    first_angle,
    increment,
    boxes,
    box_cos,
    box_sin,
    circles,
    max_distance,
    out_d,
    out_i,
):
    """:func:`cast_rays` for a full-circle fan of evenly spaced beams, with angular culling.

    Beam ``k`` points at world angle ``yaw + first_angle + k * increment`` (``increment`` =
    2 pi / B); ``beam_directions`` holds the beams' unit vectors in the robot frame. Each
    primitive is tested only against the beams within its angular span (plus one beam each
    side), in contiguous runs of beams that vectorise (:func:`_box_span`, :func:`_circle_span`);
    per ray and primitive the arithmetic is :func:`cast_rays`'s, so results are equal.
    """
    num_beams = beam_directions.shape[0]
    num_boxes = boxes.shape[0]
    c = math.cos(yaw)
    s = math.sin(yaw)
    world_x = np.empty(num_beams)
    world_y = np.empty(num_beams)
    t = np.empty(num_beams)
    for k in range(num_beams):
        bx = beam_directions[k, 0]
        by = beam_directions[k, 1]
        world_x[k] = bx * c - by * s
        world_y[k] = bx * s + by * c
        out_d[k] = math.inf
        out_i[k] = -1
    phi0 = yaw + first_angle
    for j in range(num_boxes + circles.shape[0]):
        everywhere = False
        if j < num_boxes:
            cx, cy = boxes[j, 0], boxes[j, 1]
            bc, bs = box_cos[j], box_sin[j]
            lx = (ox - cx) * bc + (oy - cy) * bs
            ly = -(ox - cx) * bs + (oy - cy) * bc
            qx = abs(lx) - boxes[j, 2]
            qy = abs(ly) - boxes[j, 3]
            if qx <= 0.0 and qy <= 0.0:
                everywhere = True
            elif math.hypot(max(qx, 0.0), max(qy, 0.0)) > max_distance:
                continue
            centre = math.atan2(cy - oy, cx - ox)
            low = math.inf
            high = -math.inf
            for sx in (-1.0, 1.0):
                for sy in (-1.0, 1.0):
                    px = cx + sx * boxes[j, 2] * bc - sy * boxes[j, 3] * bs
                    py = cy + sx * boxes[j, 2] * bs + sy * boxes[j, 3] * bc
                    rel = _wrap(math.atan2(py - oy, px - ox) - centre)
                    low = min(low, rel)
                    high = max(high, rel)
        else:
            m = j - num_boxes
            cx, cy, radius = circles[m, 0], circles[m, 1], circles[m, 2]
            distance = math.hypot(cx - ox, cy - oy)
            if distance <= radius:
                everywhere = True
            elif distance - radius > max_distance:
                continue
            centre = math.atan2(cy - oy, cx - ox)
            half = math.asin(min(1.0, radius / distance)) if not everywhere else math.pi
            low = -half
            high = half
        if everywhere or high - low >= math.pi:
            first, last = 0, num_beams - 1
        else:
            start = _wrap(centre + low - phi0)
            first = math.floor(start / increment) - 1
            last = math.ceil((start + high - low) / increment) + 1
            if last - first + 1 > num_beams:
                first, last = 0, num_beams - 1
        if first < 0:
            first += num_beams
            last += num_beams
        # beams first..last, wrapped past the last beam: two contiguous runs
        for low_k, high_k in ((first, min(last, num_beams - 1)), (0, last - num_beams)):
            if high_k < low_k:
                continue
            if j < num_boxes:
                _box_span(ox, oy, world_x, world_y, boxes, box_cos, box_sin, j, low_k, high_k, t)
            else:
                _circle_span(ox, oy, world_x, world_y, circles, j - num_boxes, low_k, high_k, t)
            _keep_nearer(t, low_k, high_k, j, out_d, out_i)
    _finish(out_d, out_i, max_distance)


@numba.njit(cache=True, nogil=True)
def move_robots(
    poses, targets, moving, boxes, box_cos, box_sin, circles, counts, is_target, events
):
    """Move robot ``i`` (where ``moving[i]``) along the straight path to its target.

    ``poses`` ``(N, 3)`` (x, y, yaw; world frame, metres, radians) is updated in place;
    ``targets`` ``(N, 2)`` holds the clipped targets in the robot frame (metres). Robot ``i``'s
    configuration space is ``boxes[i, :counts[i, 0]]`` and ``circles[i, :counts[i, 1]]`` (with
    the boxes' yaw cosines and sines), ``is_target[i, j]`` flags its target pieces by primitive
    index. ``events[i]`` gets 0 (none), 1 (reached) or 2 (collision), the order of
    :data:`lidar_nav_envs.task.EVENTS`. The arithmetic is ``LidarNavEnv._move``'s, step for step.
    """
    ray = np.empty((1, 2))
    hit_d = np.empty(1)
    hit_i = np.empty(1, dtype=np.int64)
    for i in range(poses.shape[0]):
        if not moving[i]:
            continue
        x = poses[i, 0]
        y = poses[i, 1]
        yaw = poses[i, 2]
        c = math.cos(yaw)
        s = math.sin(yaw)
        tx = targets[i, 0]
        ty = targets[i, 1]
        end_x = x + c * tx - s * ty
        end_y = y + s * tx + c * ty
        dx = end_x - x
        dy = end_y - y
        length = math.sqrt(dx * dx + dy * dy)
        if length == 0.0:
            ux, uy = 1.0, 0.0
        else:
            ux, uy = dx / length, dy / length
        ray[0, 0] = ux
        ray[0, 1] = uy
        nb = counts[i, 0]
        nc = counts[i, 1]
        cast_rays(
            x, y, ray, boxes[i, :nb], box_cos[i, :nb], box_sin[i, :nb], circles[i, :nc], length,
            hit_d, hit_i,
        )  # fmt: skip
        heading = math.atan2(uy, ux) if length > 0.0 else yaw
        piece = hit_i[0]
        if piece < 0:
            events[i] = 0
            poses[i, 0] = end_x
            poses[i, 1] = end_y
        else:
            events[i] = 1 if piece < nb + nc and is_target[i, piece] else 2
            poses[i, 0] = x + ux * hit_d[0]
            poses[i, 1] = y + uy * hit_d[0]
        poses[i, 2] = heading


@numba.njit(cache=True, nogil=True)
def cast_fans(
    origins,
    yaws,
    which,
    beam_directions,
    first_angle,
    increment,
    boxes,
    box_cos,
    box_sin,
    circles,
    counts,
    max_range,
    out_d,
):
    """:func:`cast_fan` for the robots ``which``: robot ``i`` scans from ``origins[i]`` with yaw
    ``yaws[i]`` in its scene ``boxes[i, :counts[i, 0]]``, ``circles[i, :counts[i, 1]]``; the
    distances go to ``out_d[i]`` (``inf`` = no hit)."""
    indices = np.empty(beam_directions.shape[0], dtype=np.int64)
    for i in which:
        nb = counts[i, 0]
        nc = counts[i, 1]
        cast_fan(
            origins[i, 0], origins[i, 1], yaws[i], beam_directions, first_angle, increment,
            boxes[i, :nb], box_cos[i, :nb], box_sin[i, :nb], circles[i, :nc], max_range,
            out_d[i], indices,
        )  # fmt: skip


@numba.njit(cache=True, nogil=True)
def target_geometry(poses, target_is_box, target_shape, robot_radius, relative, gap):
    """The target in each robot's frame and the gap between the robot's disc and its surface.

    ``target_shape[i]`` is the target's box row ``(cx, cy, hx, hy, yaw)`` or, where
    ``target_is_box[i]`` is false, its circle ``(cx, cy, radius, 0, 0)``. Writes ``relative``
    ``(N, 2)`` (robot frame, metres) and ``gap`` ``(N,)`` (metres), mirroring
    ``LidarNavEnv._target_relative`` and :func:`lidar_nav_envs.task.target_gap`.
    """
    for i in range(poses.shape[0]):
        x = poses[i, 0]
        y = poses[i, 1]
        c = math.cos(poses[i, 2])
        s = math.sin(poses[i, 2])
        cx = target_shape[i, 0]
        cy = target_shape[i, 1]
        dx = cx - x
        dy = cy - y
        relative[i, 0] = c * dx + s * dy
        relative[i, 1] = -s * dx + c * dy
        if target_is_box[i]:
            bc = math.cos(target_shape[i, 4])
            bs = math.sin(target_shape[i, 4])
            qx = abs((x - cx) * bc + (y - cy) * bs) - target_shape[i, 2]
            qy = abs(-(x - cx) * bs + (y - cy) * bc) - target_shape[i, 3]
            ox = max(qx, 0.0)
            oy = max(qy, 0.0)
            distance = math.sqrt(ox * ox + oy * oy) + min(max(qx, qy), 0.0)
        else:
            distance = math.sqrt((x - cx) * (x - cx) + (y - cy) * (y - cy)) - target_shape[i, 2]
        gap[i] = distance - robot_radius


@numba.njit(cache=True, nogil=True)
def noisy_ranges(distances, noise, std, min_range, max_range, out):
    """Float32 ranges of ``distances`` ``(N, B)`` (float64 metres, ``inf`` = no hit) into
    ``out`` with the standard normal draws ``noise`` (float32 ``(N, B)``, or ``(0, 0)`` for no
    range noise) times ``std`` added and clipped to ``[min_range, max_range]``; beams without a
    valid true return get 0. ``std``, ``min_range`` and ``max_range`` are float32, so every
    operation is float32 as in :meth:`lidar_nav_envs.sensor.LidarConfig.noisy_ranges`, its
    reference (one pass instead of numpy's six)."""
    noisy = noise.shape[0] > 0
    for i in range(distances.shape[0]):
        for k in range(distances.shape[1]):
            r = np.float32(distances[i, k])
            if r >= min_range and r <= max_range:
                if noisy:
                    r = r + noise[i, k] * std
                    r = min(max(r, min_range), max_range)
                out[i, k] = r
            else:
                out[i, k] = np.float32(0.0)


@numba.njit(cache=True, nogil=True)
def draw_pixels(scans, tables, params, out, value):
    """Set the pixel of every valid beam end point of ``scans`` ``(N, B)`` to ``value``.

    ``tables`` ``(2, B)`` float64 holds each beam's row and column coefficient and ``params``
    float64 ``(row_offset, col_offset, max_range, size)``: ``row = r * tables[0, k] +
    row_offset``, ``col = r * tables[1, k] + col_offset`` are the fractional pixel coordinates of
    beam ``k`` at range ``r``, exactly as :func:`lidar_nav_envs.preprocessing.occupancy_images`
    computes them. A beam is drawn when ``0 < r <= max_range`` (False for NaN) and both
    coordinates lie in ``[0, size)``. ``out`` is ``(N, size * size)``, C-contiguous: the images
    flattened. Two passes per scan: a branch-free one that LLVM vectorises computes each beam's
    flat pixel index (``-1`` when not drawn), then the pixels are set (about 1.5 ns per beam).
    """
    row_coef = tables[0]
    col_coef = tables[1]
    row_offset = params[0]
    col_offset = params[1]
    max_range = params[2]
    limit = params[3]
    size = np.int64(limit)
    beams = scans.shape[1]
    index = np.empty(beams, dtype=np.int64)
    for n in range(scans.shape[0]):
        scan = scans[n]
        for k in range(beams):
            r = np.float64(scan[k])
            row = r * row_coef[k] + row_offset
            col = r * col_coef[k] + col_offset
            drawn = (r > 0.0) & (r <= max_range) & (row >= 0.0) & (row < limit)
            drawn &= (col >= 0.0) & (col < limit)
            flat = np.int64(row) * size + np.int64(col)
            index[k] = flat if drawn else -1
        image = out[n]
        for k in range(beams):
            if index[k] >= 0:
                image[index[k]] = value


@numba.njit(cache=True, nogil=True)
def fill_interpolate(scans, max_range, circular, out):
    """Invalid beams of float32 ``scans`` ``(N, B)`` -> mean of the nearest valid neighbours.

    Mirrors ``fill_invalid_ranges(..., fill="interpolate")`` in float32, step for step.
    """
    beams = scans.shape[1]
    before = np.empty(beams, dtype=np.int64)
    for n in range(scans.shape[0]):
        first = -1
        last = -1
        for k in range(beams):
            x = scans[n, k]
            if x > 0.0 and x <= max_range:
                if first < 0:
                    first = k
                last = k
        if first < 0:
            for k in range(beams):
                out[n, k] = max_range
            continue
        previous = last if circular else -1
        for k in range(beams):
            x = scans[n, k]
            if x > 0.0 and x <= max_range:
                previous = k
            before[k] = previous
        following = first if circular else beams
        for k in range(beams - 1, -1, -1):
            x = scans[n, k]
            if x > 0.0 and x <= max_range:
                following = k
                out[n, k] = x
                continue
            total = np.float32(0.0)
            count = np.float32(0.0)
            if before[k] >= 0:
                total += scans[n, before[k]]
                count += np.float32(1.0)
            if following < beams:
                total += scans[n, following]
                count += np.float32(1.0)
            out[n, k] = total / count


@numba.njit(cache=True, nogil=True)
def mark_within(x_min, y_min, cell, boxes, box_cos, box_sin, circles, distance, mask):
    """Set ``mask[i, j]`` where cell centre ``(i, j)`` lies within ``distance`` of a primitive.

    Mirrors :func:`lidar_nav_envs.geometry.within_distance` (each primitive visits only its
    bounding window of cells).
    """
    nx, ny = mask.shape
    for j in range(boxes.shape[0] + circles.shape[0]):
        if j < boxes.shape[0]:
            cx, cy, hx, hy = boxes[j, 0], boxes[j, 1], boxes[j, 2], boxes[j, 3]
            c, s = abs(box_cos[j]), abs(box_sin[j])
            reach_x = hx * c + hy * s + distance  # the rotated box's bounding box, grown
            reach_y = hx * s + hy * c + distance
        else:
            m = j - boxes.shape[0]
            cx, cy, radius = circles[m, 0], circles[m, 1], circles[m, 2]
            reach_x = reach_y = radius + distance
        i0 = max(0, math.floor((cx - reach_x - x_min) / cell))
        i1 = min(nx, math.ceil((cx + reach_x - x_min) / cell) + 1)
        j0 = max(0, math.floor((cy - reach_y - y_min) / cell))
        j1 = min(ny, math.ceil((cy + reach_y - y_min) / cell) + 1)
        for i in range(i0, i1):
            px = x_min + (i + 0.5) * cell
            for k in range(j0, j1):
                if mask[i, k]:
                    continue
                py = y_min + (k + 0.5) * cell
                if j < boxes.shape[0]:
                    rel_x = px - cx
                    rel_y = py - cy
                    qx = abs(rel_x * box_cos[j] + rel_y * box_sin[j]) - hx
                    qy = abs(-rel_x * box_sin[j] + rel_y * box_cos[j]) - hy
                    sd = math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)
                else:
                    sd = math.hypot(px - cx, py - cy) - radius
                if sd < distance:
                    mask[i, k] = True


@numba.njit(cache=True, nogil=True)
def mark_beams(xs, ys, ends_x, ends_y, hit, x0, y0, resolution, free, occupied):
    """Mark the cells each beam passes (free) and, where ``hit``, ends in (occupied).

    Beam ``(k, b)`` runs from ``(xs[k], ys[k])`` to ``(ends_x[k, b], ends_y[k, b])``, sampled
    every half cell (the end point's own cell is not marked free); NaN ends are skipped.
    """
    nx, ny = free.shape
    step = resolution / 2.0
    for k in range(ends_x.shape[0]):
        for b in range(ends_x.shape[1]):
            dx = ends_x[k, b] - xs[k]
            dy = ends_y[k, b] - ys[k]
            length = math.hypot(dx, dy)
            if not length > 0.0:
                continue
            count = int(length / step)
            for s in range(count):
                t = s * step / length
                i = math.floor((xs[k] + dx * t - x0) / resolution)
                j = math.floor((ys[k] + dy * t - y0) / resolution)
                if 0 <= i < nx and 0 <= j < ny:
                    free[i, j] = True
            if hit[k, b]:
                i = math.floor((ends_x[k, b] - x0) / resolution)
                j = math.floor((ends_y[k, b] - y0) / resolution)
                if 0 <= i < nx and 0 <= j < ny:
                    occupied[i, j] = True


@numba.njit(cache=True, nogil=True)
def point_clearance(x, y, boxes, circles):
    """Signed distance from ``(x, y)`` to the nearest box or circle (``inf`` if none)."""
    best = math.inf
    for j in range(boxes.shape[0]):
        c = math.cos(boxes[j, 4])
        s = math.sin(boxes[j, 4])
        rel_x = x - boxes[j, 0]
        rel_y = y - boxes[j, 1]
        qx = abs(rel_x * c + rel_y * s) - boxes[j, 2]
        qy = abs(-rel_x * s + rel_y * c) - boxes[j, 3]
        d = math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)
        best = min(best, d)
    for j in range(circles.shape[0]):
        best = min(best, math.hypot(x - circles[j, 0], y - circles[j, 1]) - circles[j, 2])
    return best


@numba.njit(cache=True, nogil=True)
def inflate_into(boxes, box_cos, box_sin, circles, margins, grown, out_boxes, out_circles, source):
    """The pieces of :func:`lidar_nav_envs.geometry.inflate` (its ``_inflate_into``, number for
    number): ``grown`` indexes the boxes with a positive margin, ``box_cos``/``box_sin`` are
    numpy's cosines and sines of the box yaws."""
    n_boxes = boxes.shape[0]
    first_circle = n_boxes + grown.shape[0]
    for j in range(n_boxes):
        out_boxes[j, :] = boxes[j, :]
        out_boxes[j, 2] += margins[j]
        source[j] = j
    for k in range(grown.shape[0]):
        j = grown[k]
        m = margins[j]
        out_boxes[n_boxes + k, :] = boxes[j, :]
        out_boxes[n_boxes + k, 3] += m
        source[n_boxes + k] = j
        c, s = box_cos[j], box_sin[j]
        for corner in range(4):  # box_corners' order: (-x, -y), (+x, -y), (+x, +y), (-x, +y)
            lx = (-1.0 if corner == 0 or corner == 3 else 1.0) * boxes[j, 2]
            ly = (-1.0 if corner < 2 else 1.0) * boxes[j, 3]
            row = 4 * k + corner
            out_circles[row, 0] = boxes[j, 0] + c * lx - s * ly
            out_circles[row, 1] = boxes[j, 1] + s * lx + c * ly
            out_circles[row, 2] = m
            source[first_circle + row] = j
    n_corners = 4 * grown.shape[0]
    for q in range(circles.shape[0]):
        out_circles[n_corners + q, 0] = circles[q, 0]
        out_circles[n_corners + q, 1] = circles[q, 1]
        out_circles[n_corners + q, 2] = circles[q, 2] + margins[n_boxes + q]
        source[first_circle + n_corners + q] = n_boxes + q


@numba.njit(cache=True, nogil=True)
def flood_fill(free, seeds, out):
    """Write into ``out`` the row-major flat indices (ascending) of the cells of ``free``
    ``(nx, ny)`` joined to a cell of ``seeds & free`` through 4-connected free cells; their
    count. Mirrors :func:`lidar_nav_envs.geometry.connected_to`."""
    nx, ny = free.shape
    reached = np.zeros((nx, ny), dtype=np.bool_)
    stack = np.empty(nx * ny, dtype=np.int64)
    top = 0
    for i in range(nx):
        for j in range(ny):
            if seeds[i, j] and free[i, j]:
                reached[i, j] = True
                stack[top] = i * ny + j
                top += 1
    while top > 0:
        top -= 1
        i, j = divmod(stack[top], ny)
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, b = i + di, j + dj
            if 0 <= a < nx and 0 <= b < ny and free[a, b] and not reached[a, b]:
                reached[a, b] = True
                stack[top] = a * ny + b
                top += 1
    count = 0
    for i in range(nx):
        for j in range(ny):
            if reached[i, j]:
                out[count] = i * ny + j
                count += 1
    return count


@numba.njit(cache=True, nogil=True)
def first_start_candidate(
    points, boxes, box_cos, box_sin, circles, target, robot_radius, needed, min_target_gap
):
    """Index of the first point ``(P, 2)`` at least ``needed`` from every primitive whose disc
    of ``robot_radius`` is at least ``min_target_gap`` from primitive ``target``; -1 if none.

    Mirrors the check of :func:`lidar_nav_envs.task.sample_start_pose` (``clearance`` and
    ``target_clearance``, ``box_cos``/``box_sin`` numpy's cosines and sines of the box yaws).
    """
    n_boxes = boxes.shape[0]
    for p in range(points.shape[0]):
        x = points[p, 0]
        y = points[p, 1]
        nearest = math.inf
        to_target = math.inf
        for j in range(n_boxes):
            c = box_cos[j]
            s = box_sin[j]
            rel_x = x - boxes[j, 0]
            rel_y = y - boxes[j, 1]
            qx = abs(rel_x * c + rel_y * s) - boxes[j, 2]
            qy = abs(-rel_x * s + rel_y * c) - boxes[j, 3]
            d = math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)
            nearest = min(nearest, d)
            if j == target:
                to_target = d
        for q in range(circles.shape[0]):
            d = math.hypot(x - circles[q, 0], y - circles[q, 1]) - circles[q, 2]
            nearest = min(nearest, d)
            if n_boxes + q == target:
                to_target = d
        if nearest >= needed and to_target - robot_radius >= min_target_gap:
            return p
    return -1


@numba.njit(cache=True, nogil=True)
def inflate_rooms(
    boxes, box_cos, box_sin, circles, margins, grown, slots, out_boxes, out_circles, source
):
    """:func:`inflate_into` for many rooms of one layout: room ``k``'s ``boxes[k]``,
    ``box_cos[k]``, ``box_sin[k]`` and ``circles[k]`` (the same counts and ``margins`` for
    every room) into slot ``slots[k]`` of the packed ``out_boxes``/``out_circles`` (which may be
    wider), its pieces' sources into ``source[k]``."""
    for k in range(boxes.shape[0]):
        slot = slots[k]
        inflate_into(
            boxes[k], box_cos[k], box_sin[k], circles[k], margins, grown, out_boxes[slot],
            out_circles[slot], source[k],
        )  # fmt: skip


@numba.njit(cache=True, nogil=True)
def first_start_candidates(
    points, boxes, box_cos, box_sin, circles, target, robot_radius, needed, min_target_gap, out
):
    """:func:`first_start_candidate` for many rooms of one layout: room ``k``'s candidates
    ``points[k]`` against its ``boxes[k]`` and ``circles[k]``, the answer in ``out[k]``."""
    for k in range(points.shape[0]):
        out[k] = first_start_candidate(
            points[k], boxes[k], box_cos[k], box_sin[k], circles[k], target, robot_radius,
            needed, min_target_gap,
        )  # fmt: skip


def warm_up() -> None:
    """Compile (or load from numba's on-disk cache) every kernel."""
    d = np.empty(4)
    i = np.empty(4, dtype=np.int64)
    boxes = np.array([[2.0, 0.0, 0.5, 0.5, 0.0]])
    circles = np.array([[0.0, 3.0, 0.5]])
    angles = -math.pi + np.arange(4) * (math.pi / 2)
    directions = np.column_stack([np.cos(angles), np.sin(angles)])
    args = (boxes, np.ones(1), np.zeros(1), circles, 10.0, d, i)
    cast_rays(0.0, 0.0, directions, *args)
    cast_fan(0.0, 0.0, 0.1, directions, -math.pi, math.pi / 2, *args)
    counts = np.ones((1, 2), dtype=np.int64)
    poses = np.zeros((1, 3))
    move_robots(
        poses, np.ones((1, 2)), np.ones(1, dtype=np.bool_), boxes[None], np.ones((1, 1)),
        np.zeros((1, 1)), circles[None], counts, np.zeros((1, 2), dtype=np.bool_),
        np.zeros(1, dtype=np.int8),
    )  # fmt: skip
    cast_fans(
        poses[:, :2], poses[:, 2], np.zeros(1, dtype=np.int64), directions, -math.pi,
        math.pi / 2, boxes[None], np.ones((1, 1)), np.zeros((1, 1)), circles[None], counts, 10.0,
        np.empty((1, 4)),
    )  # fmt: skip
    target_geometry(
        poses, np.zeros(1, dtype=np.bool_), np.zeros((1, 5)), 0.1, np.empty((1, 2)), np.empty(1)
    )
    f32 = np.float32
    for noise in (np.zeros((1, 4), dtype=f32), np.zeros((0, 0), dtype=f32)):
        noisy_ranges(np.ones((1, 4)), noise, f32(0.01), f32(0.05), f32(10.0), np.empty((1, 4), f32))
    grown = np.zeros(1, dtype=np.int64)
    inflate_into(
        boxes, np.ones(1), np.zeros(1), circles, np.ones(2), grown, np.empty((2, 5)),
        np.empty((5, 3)), np.empty(7, dtype=np.int64),
    )  # fmt: skip
    mask = np.ones((2, 2), dtype=np.bool_)
    flood_fill(mask, mask, np.empty(4, dtype=np.int64))
    first_start_candidate(
        np.zeros((2, 2)), boxes, np.ones(1), np.zeros(1), circles, 1, 0.1, 0.2, 0.5
    )
    first_start_candidates(
        np.zeros((1, 2, 2)), boxes[None], np.ones((1, 1)), np.zeros((1, 1)), circles[None], 1,
        0.1, 0.2, 0.5, np.empty(1, dtype=np.int64),
    )  # fmt: skip
    inflate_rooms(
        boxes[None], np.ones((1, 1)), np.zeros((1, 1)), circles[None], np.ones(2), grown,
        np.zeros(1, dtype=np.int64), np.empty((1, 2, 5)), np.empty((1, 5, 3)),
        np.empty((1, 7), dtype=np.int64),
    )  # fmt: skip
    fill_interpolate(
        np.ones((1, 4), dtype=np.float32),
        np.float32(10.0),
        True,
        np.empty((1, 4), dtype=np.float32),
    )
    for dtype in (np.float32, np.float64):
        for out_dtype, value in ((np.bool_, True), (np.uint8, 255)):
            draw_pixels(
                np.ones((1, 4), dtype=dtype),
                np.ones((2, 4)),
                np.array([0.0, 0.0, 10.0, 4.0]),
                np.zeros((1, 16), dtype=out_dtype),
                out_dtype(value),
            )
