"""The paper's preprocessing: lidar ranges -> a local, egocentric, binary occupancy image.

Every valid beam end point is drawn as one occupied pixel of a square image centred on the robot
(the paper's "local image", 320 x 320 pixels over 20 m x 20 m). Plain numpy: no torch, no
simulator. Lengths are metres, angles radians, as in :mod:`lidar_nav_envs.geometry`.

Image convention
----------------
The image is egocentric: the robot centre lies at the image centre (the corner shared by pixels
``size/2-1`` and ``size/2``); the robot's forward axis (+x) points UP (towards row 0), its left
(+y) points LEFT (towards column 0). A robot-frame point ``(x, y)`` lies in pixel
``row = floor(size/2 - x / resolution)``, ``col = floor(size/2 - y / resolution)``; points whose
row or col falls outside ``[0, size)`` are dropped. Image value True/1 = occupied (a beam end
point falls in it), False/0 = free/unknown. Arrays index as ``image[..., row, col]``.

Which beams are drawn
---------------------
A beam is dropped when its range is ``<= 0`` (:data:`~lidar_nav_envs.sensor.INVALID_RANGE`, or
negative), not finite (NaN, +-inf) or above :attr:`OccupancyImageConfig.max_range` (the paper's
10 m normalisation range). A beam's end point is ``mount + range * (cos a, sin a)`` with ``a``
from :attr:`LidarConfig.beam_angles <lidar_nav_envs.sensor.LidarConfig.beam_angles>` (robot
frame, mount yaw included) and ``mount = (mount_x, mount_y)``, so several sensors on one robot
draw into one common robot-centred image (pass the same ``out=`` array, or use
:func:`occupancy_image_of_sensors`). Pixel coordinates are evaluated in float64; a point within
about 1e-13 m of a pixel edge may fall on either side of it. As the robot centre is a pixel
corner, that includes end points on the robot's own axes (a sideways beam's x is ~1e-16 m).

Reconstructed ranges
--------------------
A reconstructed range vector (e.g. a decoder's output, possibly holding negative, NaN or
out-of-range values) goes through the very same :func:`occupancy_images`: it is the
"ranges -> image" helper that benchmarks use to compare range-based autoencoders with image-based
ones, and any value that is not a valid range is simply dropped, as for a real scan.

Speed
-----
Vectorised over the whole batch (no Python loop over scans); the per-sensor cos/sin tables are
cached per (hashable, frozen) :class:`~lidar_nav_envs.sensor.LidarConfig`. About 30 us for one
1080-beam scan (mostly numpy's per-call overhead) and 1.3-1.4 ms for a batch of 64 on a 2-core
CPU; about 0.3 ms of the batch is allocating and first touching the 6.5 MB of output, which a
reused, cleared ``out=`` array saves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lidar_nav_envs._optional import compiled_kernels
from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.sensor import LidarConfig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__ = [
    "DEFAULT_IMAGE_CONFIG",
    "INVALID_FILLS",
    "ImageDrawer",
    "OccupancyImageConfig",
    "fill_invalid_ranges",
    "occupancy_image_of_sensors",
    "occupancy_images",
    "scan_end_points",
]


@dataclass(frozen=True)
class OccupancyImageConfig:
    """Geometry of the egocentric occupancy image (see the module docstring for orientation).

    The image is a square of ``extent x extent`` metres centred on the robot, sampled by
    ``size x size`` pixels: row 0 is the robot's front edge (+x), column 0 its left edge (+y).

    Attributes:
        size: pixels per side (the paper: 320).
        extent: metres per side (the paper: 20 m, i.e. 10 m each way from the robot centre).
        max_range: ranges above this (metres) are dropped: the paper's normalisation range (10 m).
    """

    size: int = 320
    extent: float = 20.0
    max_range: float = 10.0

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_integer(name, "size", self.size, low=1, high=8192)
        check_number(name, "extent", self.extent, low=0.0, high=1000.0, low_inclusive=False)
        check_number(name, "max_range", self.max_range, low=0.0, high=1000.0, low_inclusive=False)

    @property
    def resolution(self) -> float:
        """Metres per pixel (``extent / size``; 0.0625 m by default)."""
        return self.extent / self.size

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(size, size)`` of one image (rows, columns)."""
        return (self.size, self.size)

    def pixel_of(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Fractional ``(row, col)`` of robot-frame points ``(..., 2)`` (metres); their floor
        is the pixel a point falls in (outside ``[0, size)``: off the image)."""
        p = np.asarray(points, dtype=np.float64)
        return self.size / 2 - p[..., 0] / self.resolution, self.size / 2 - p[
            ..., 1
        ] / self.resolution


DEFAULT_IMAGE_CONFIG = OccupancyImageConfig()
"""The paper's image: 320 x 320 pixels over 20 m x 20 m, ranges up to 10 m."""


def _affine_end_points(
    scans: NDArray[np.floating], coef: FloatArray, offset: FloatArray
) -> FloatArray:
    """The one polar -> Cartesian step: ``offset[k] + scans * coef[k]`` for ``k = 0, 1``.

    ``scans`` has shape ``(N, B)`` and must be finite (``inf * 0`` would be NaN), ``coef``
    ``(2, 1, B)`` and ``offset`` ``(2, 1, 1)``; the result is float64 of shape ``(2, N, B)``.
    With ``coef = (cos a, sin a)`` of the beam angles and ``offset = (mount_x, mount_y)``
    (:func:`_end_point_tables`) it holds the robot-frame end points ``(x, y)``;
    :func:`_pixel_tables` folds the pixel mapping into ``coef`` and ``offset`` so that the same
    step yields the fractional pixel coordinates ``(row, col)``.
    """
    points = np.multiply(scans, coef, dtype=np.float64)
    points += offset
    return points


@lru_cache(maxsize=128)
def _end_point_tables(lidar: LidarConfig) -> tuple[FloatArray, FloatArray]:
    """Read-only ``(cos a, sin a)`` of the beam angles (robot frame) and the mount, per sensor.

    Shapes ``(2, 1, B)`` and ``(2, 1, 1)``, ready for :func:`_affine_end_points`.
    """
    angles = np.asarray(lidar.beam_angles, dtype=np.float64)
    coef = np.stack([np.cos(angles), np.sin(angles)])[:, None, :]
    offset = np.array([lidar.mount_x, lidar.mount_y], dtype=np.float64).reshape(2, 1, 1)
    coef.setflags(write=False)
    offset.setflags(write=False)
    return coef, offset


@lru_cache(maxsize=128)
def _pixel_tables(
    lidar: LidarConfig, config: OccupancyImageConfig
) -> tuple[FloatArray, FloatArray]:
    """:func:`_end_point_tables` mapped to fractional pixel coordinates ``(row, col)``.

    ``row = size/2 - (mount_x + r cos a) / res = (size/2 - mount_x/res) + r * (-cos a / res)``,
    and likewise ``col`` with ``y``.
    """
    coef, offset = _end_point_tables(lidar)
    scale = -1.0 / config.resolution
    pixel_coef = coef * scale
    pixel_offset = config.size / 2 + offset * scale
    pixel_coef.setflags(write=False)
    pixel_offset.setflags(write=False)
    return pixel_coef, pixel_offset


def _as_ranges(ranges: ArrayLike, lidar: LidarConfig) -> NDArray[np.floating]:
    r = np.asarray(ranges)
    if r.dtype.kind in "biu":
        r = r.astype(np.float64)
    elif r.dtype.kind != "f":
        raise TypeError(f"ranges must be a float array (metres), got dtype {r.dtype}")
    if r.ndim == 0:
        raise ValueError("ranges must have shape (num_beams,) or (N, num_beams), got a scalar")
    if r.shape[-1] != lidar.num_beams:
        raise ValueError(
            f"ranges has {r.shape[-1]} beams (shape {r.shape}) but the lidar has "
            f"num_beams={lidar.num_beams}"
        )
    return r


def scan_end_points(
    ranges: ArrayLike, lidar: LidarConfig, *, max_range: float = math.inf
) -> tuple[FloatArray, BoolArray]:
    """Robot-frame end points of a scan's beams.

    Args:
        ranges: ranges in metres, shape ``(..., num_beams)``.
        lidar: the sensor (beam angles and mounting offset).
        max_range: beams with a longer range count as invalid (metres; default: none).

    Returns:
        ``points`` of shape ``(..., num_beams, 2)`` with ``(x, y)`` in metres in the robot frame
        (``mount + range * (cos a, sin a)``; NaN for invalid beams) and the ``valid`` mask of
        shape ``(..., num_beams)``: range finite, ``> 0`` (not ``INVALID_RANGE``) and
        ``<= max_range``.
    """
    r = _as_ranges(ranges, lidar)
    valid = r > 0.0  # False for NaN
    valid &= r <= max_range  # False for NaN and +inf
    scans = np.where(valid, r, 0.0).reshape(-1, lidar.num_beams)
    points = _affine_end_points(scans, *_end_point_tables(lidar))  # (2, N, B)
    points = np.ascontiguousarray(np.moveaxis(points, 0, -1)).reshape(*r.shape, 2)
    points[~valid] = np.nan
    return points, valid


def occupancy_images(
    ranges: ArrayLike,
    lidar: LidarConfig,
    config: OccupancyImageConfig = DEFAULT_IMAGE_CONFIG,
    *,
    out: BoolArray | None = None,
) -> BoolArray:
    """Binary egocentric occupancy image(s) of one sensor's scan(s).

    Args:
        ranges: ranges in metres, shape ``(num_beams,)`` or ``(N, num_beams)`` (any leading
            batch shape works). Beams with range ``<= 0`` (``INVALID_RANGE``), not finite or
            above ``config.max_range`` are dropped. Real scans and reconstructed range vectors
            (a decoder's output) are treated alike.
        lidar: the sensor that took the scan: beam angles (robot frame, mount yaw included) and
            mounting offset ``(mount_x, mount_y)``.
        config: the image geometry (size, extent, max_range).
        out: optional bool or uint8 array of shape ``ranges.shape[:-1] + (size, size)``; the
            end points are set in it (True, or 255 for uint8; nothing is cleared) and it is
            returned. This is how several
            sensors (any beam counts, fields of view and mounting poses) draw into one image.

    Returns:
        Bool array of shape ``(size, size)`` or ``(N, size, size)``: True where a beam end point
        falls (row 0 = the robot's front edge, column 0 = its left edge; see the module
        docstring).

    Raises:
        ValueError: ``ranges`` does not have ``lidar.num_beams`` beams, or ``out`` has the wrong
            shape.
        TypeError: ``ranges`` is not numeric, or ``out`` is not a bool or uint8 numpy array.
    """
    r = _as_ranges(ranges, lidar)
    size = config.size
    shape = (*r.shape[:-1], size, size)
    if out is None:
        out = np.zeros(shape, dtype=np.bool_)
    else:
        if not isinstance(out, np.ndarray) or out.dtype not in (np.bool_, np.uint8):
            got = f"dtype {out.dtype}" if isinstance(out, np.ndarray) else type(out).__name__
            raise TypeError(f"out must be a numpy bool or uint8 array, got {got}")
        if out.shape != shape:
            raise ValueError(
                f"out has shape {out.shape}, but ranges of shape {r.shape} need {shape}"
            )
    scans = r.reshape(-1, lidar.num_beams)
    target = out[None] if out.ndim == 2 else out if out.ndim == 3 else None
    drawer = ImageDrawer(lidar, config)
    if target is not None:
        drawer(scans, target)
    else:
        _draw_with_numpy(scans, lidar, config, out)
    return out


class ImageDrawer:
    """The pixel step of :func:`occupancy_images` for one sensor and image config, prepared once.

    ``drawer(scans, out)`` sets the pixels of ``scans`` ``(N, num_beams)`` (float, metres) in
    ``out`` ``(N, size, size)`` (bool or uint8: True or 255) without re-checking its arguments:
    the hot-path form that wrappers call every step. Compiled with numba where installed.
    """

    def __init__(self, lidar: LidarConfig, config: OccupancyImageConfig = DEFAULT_IMAGE_CONFIG):
        self.lidar = lidar
        self.config = config
        self._kernels = compiled_kernels()
        coef, offset = _pixel_tables(lidar, config)
        # The kernel's tables, prepared once (see lidar_nav_envs._compiled.draw_pixels).
        self._kernel_tables = np.ascontiguousarray(coef[:, 0, :])
        self._kernel_params = np.array(
            [offset[0, 0, 0], offset[1, 0, 0], config.max_range, config.size], dtype=np.float64
        )
        self._occupied = {np.dtype(np.bool_): np.bool_(True), np.dtype(np.uint8): np.uint8(255)}

    def __call__(self, scans: np.ndarray, out: np.ndarray) -> np.ndarray:
        if self._kernels is None:
            _draw_with_numpy(scans, self.lidar, self.config, out)
            return out
        flat = out.reshape(out.shape[0], out.shape[1] * out.shape[2])  # a view if C-contiguous
        value = self._occupied[out.dtype]
        self._kernels.draw_pixels(scans, self._kernel_tables, self._kernel_params, flat, value)
        if not out.flags.c_contiguous:
            out[...] = flat.reshape(out.shape)
        return out


def _draw_with_numpy(
    scans: NDArray[np.floating], lidar: LidarConfig, config: OccupancyImageConfig, out: np.ndarray
) -> None:
    """The reference pixel step (the compiled ``draw_pixels`` mirrors it exactly)."""
    size = config.size
    num_scans = scans.shape[0]
    valid = scans > 0.0  # False for NaN
    valid &= scans <= config.max_range  # False for NaN and +inf
    pixels = _affine_end_points(np.where(valid, scans, 0.0), *_pixel_tables(lidar, config))
    inside = pixels >= 0.0
    inside &= pixels < size
    valid &= inside[0]
    valid &= inside[1]

    # Flat index (scan * size + row) * size + col, exact in float64, then one compress.
    np.floor(pixels, out=pixels)
    flat = pixels[0]
    if num_scans > 1:
        flat += (np.arange(num_scans, dtype=np.float64) * size)[:, None]
    flat *= size
    flat += pixels[1]
    index = flat.ravel().take(np.flatnonzero(valid)).astype(np.intp)
    occupied = True if out.dtype == np.bool_ else 255
    if out.flags.c_contiguous:
        out.reshape(-1)[index] = occupied
    else:
        out.flat[index] = occupied


def occupancy_image_of_sensors(
    scans: Sequence[tuple[ArrayLike, LidarConfig]],
    config: OccupancyImageConfig = DEFAULT_IMAGE_CONFIG,
) -> BoolArray:
    """One occupancy image of several sensors on one robot: the union of their end points.

    Args:
        scans: ``(ranges, lidar)`` pairs; each ``ranges`` has shape ``(B_k,)`` or ``(N, B_k)``
            with ``B_k = lidar.num_beams`` and the same batch shape for all pairs.
        config: the image geometry.

    Returns:
        Bool array ``(size, size)`` or ``(N, size, size)``, built with
        :func:`occupancy_images`'s ``out=``.
    """
    if len(scans) == 0:
        raise ValueError("occupancy_image_of_sensors needs at least one (ranges, lidar) pair")
    arrays = [_as_ranges(ranges, lidar) for ranges, lidar in scans]
    batch = arrays[0].shape[:-1]
    for k, array in enumerate(arrays):
        if array.shape[:-1] != batch:
            raise ValueError(f"scan {k} has batch shape {array.shape[:-1]}, but scan 0 has {batch}")
    out = np.zeros((*batch, config.size, config.size), dtype=np.bool_)
    for array, (_, lidar) in zip(arrays, scans, strict=True):
        occupancy_images(array, lidar, config, out=out)
    return out


INVALID_FILLS = ("interpolate", "max_range", "zero")
"""How :func:`fill_invalid_ranges` replaces beams without a valid return."""


def fill_invalid_ranges(
    ranges: ArrayLike, lidar: LidarConfig, *, fill: str = "interpolate"
) -> NDArray[np.float32]:
    """Ranges with every invalid beam (``<= 0``, not finite, above ``max_range``) replaced.

    Args:
        ranges: ranges in metres, shape ``(..., num_beams)``.
        lidar: the sensor (its ``max_range``, and whether it covers the full circle).
        fill: ``"interpolate"``: the average of the nearest valid beam before and after (around
            the circle for a 360 degree sensor; at the ends of a partial field of view the one
            valid neighbour), as the paper's raw-range baseline does. ``"max_range"``: as if
            nothing were there. ``"zero"``: 0. A scan without any valid beam becomes
            ``max_range`` (``"zero"``: 0) everywhere.

    Returns:
        float32 array of the input's shape.
    """
    if fill not in INVALID_FILLS:
        raise ValueError(f"fill must be one of {INVALID_FILLS}, got {fill!r}")
    r = _as_ranges(ranges, lidar)
    scans = r.reshape(-1, lidar.num_beams).astype(np.float32)
    valid = (scans > 0.0) & (scans <= lidar.max_range)  # False for NaN and inf
    if fill == "zero":
        return np.where(valid, scans, np.float32(0.0)).reshape(r.shape)
    if fill == "max_range":
        return np.where(valid, scans, np.float32(lidar.max_range)).reshape(r.shape)
    kernels = compiled_kernels()
    if kernels is not None:
        out = np.empty_like(scans)
        kernels.fill_interpolate(scans, np.float32(lidar.max_range), lidar.full_circle, out)
        return out.reshape(r.shape)
    beams = lidar.num_beams
    index = np.arange(beams)
    before = np.maximum.accumulate(np.where(valid, index, -1), axis=1)
    after = np.minimum.accumulate(np.where(valid, index, beams)[:, ::-1], axis=1)[:, ::-1]
    if lidar.full_circle:  # wrap: the last valid beam precedes the first ones, and vice versa
        before = np.where(before < 0, before[:, -1:], before)
        after = np.where(after >= beams, after[:, :1], after)
    has_before, has_after = before >= 0, after < beams
    value_before = np.take_along_axis(scans, np.clip(before, 0, beams - 1), axis=1)
    value_after = np.take_along_axis(scans, np.clip(after, 0, beams - 1), axis=1)
    total = np.where(has_before, value_before, 0.0) + np.where(has_after, value_after, 0.0)
    count = has_before.astype(np.float32) + has_after.astype(np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        neighbours = np.where(count > 0, total / count, np.float32(lidar.max_range))
    return np.where(valid, scans, neighbours).astype(np.float32).reshape(r.shape)
