"""The 2D lidar: beam layout, the no-return convention and the noise model.

Conventions used everywhere in the project
------------------------------------------
- A scan is a float32 vector of ranges in metres, one per beam, in beam order.
- Beam ``i`` points at angle ``angle_min + i * angle_increment`` in the sensor frame
  (counter-clockwise, 0 = the sensor's forward axis). With a 360 degree field of view the first
  beam points backwards (``-pi``) and the beams cover ``[-pi, pi)`` without a duplicate; with a
  smaller field of view they span ``[-fov/2, +fov/2]`` inclusive.
- :data:`INVALID_RANGE` (``0.0``) marks a beam without a valid return: nothing within
  ``max_range``, closer than ``min_range``, or invalidated by noise (as an rplidar reports).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from types import ModuleType

import numpy as np

from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.geometry import FloatArray

INVALID_RANGE = 0.0
"""The range reported for a beam without a valid return."""


@dataclass(frozen=True)
class LidarConfig:
    """A 2D lidar and its noise. Lengths in metres, angles in degrees.

    Attributes:
        num_beams: number of beams per scan.
        fov_deg: field of view, up to 360 (centred on the sensor's forward axis).
        max_range: returns beyond this distance are :data:`INVALID_RANGE`.
        min_range: returns closer than this are :data:`INVALID_RANGE`.
        mount_x, mount_y, mount_yaw_deg: the sensor's pose in the robot frame (default: at the
            robot centre, facing forward).
        range_noise_std: standard deviation of zero-mean Gaussian noise added independently to
            every valid range (the paper's "Gaussian blur" of the true measurements); the noisy
            range is clipped to ``[min_range, max_range]`` so a valid beam stays valid. 0 turns
            it off: ranges are then exact to the backend's precision.
        dropout_probability: each beam is independently invalidated (set to
            :data:`INVALID_RANGE`) with this probability (the paper's "percentile amount of beams
            randomly invalidated"). 0 turns it off.
    """

    num_beams: int = 1080
    fov_deg: float = 360.0
    max_range: float = 10.0
    min_range: float = 0.05
    mount_x: float = 0.0
    mount_y: float = 0.0
    mount_yaw_deg: float = 0.0
    range_noise_std: float = 0.01
    dropout_probability: float = 0.01

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_integer(name, "num_beams", self.num_beams, low=1, high=16384)
        check_number(name, "fov_deg", self.fov_deg, low=0.0, high=360.0, low_inclusive=False)
        check_number(name, "max_range", self.max_range, low=0.0, high=1000.0, low_inclusive=False)
        check_number(
            name, "min_range", self.min_range, low=0.0, high=self.max_range, high_inclusive=False
        )
        for field_name in ("mount_x", "mount_y"):
            check_number(name, field_name, getattr(self, field_name), low=-10.0, high=10.0)
        check_number(name, "mount_yaw_deg", self.mount_yaw_deg, low=-360.0, high=360.0)
        check_number(name, "range_noise_std", self.range_noise_std, low=0.0, high=10.0)
        check_number(name, "dropout_probability", self.dropout_probability, low=0.0, high=1.0)

    @property
    def full_circle(self) -> bool:
        return self.fov_deg >= 360.0

    @property
    def angle_min(self) -> float:
        """Angle of the first beam in the sensor frame (radians)."""
        return -math.radians(self.fov_deg) / 2

    @property
    def angle_increment(self) -> float:
        """Angle between neighbouring beams (radians)."""
        fov = math.radians(self.fov_deg)
        if self.full_circle:
            return fov / self.num_beams
        return fov / (self.num_beams - 1) if self.num_beams > 1 else 0.0

    @cached_property
    def beam_angles(self) -> FloatArray:
        """Beam angles in the *robot* frame (radians), including the mounting yaw."""
        angles = self.angle_min + self.angle_increment * np.arange(self.num_beams)
        angles = angles + math.radians(self.mount_yaw_deg)
        angles.setflags(write=False)
        return angles

    @cached_property
    def beam_directions(self) -> FloatArray:
        """Unit beam directions in the robot frame, shape ``(num_beams, 2)``."""
        directions = np.column_stack([np.cos(self.beam_angles), np.sin(self.beam_angles)])
        directions.setflags(write=False)
        return directions

    @property
    def noiseless(self) -> bool:
        return self.range_noise_std == 0.0 and self.dropout_probability == 0.0

    def measure(self, distances: FloatArray, rng: np.random.Generator) -> np.ndarray:
        """Turn true hit distances (``inf`` = no hit) into a noisy float32 scan.

        Draws from ``rng`` only where noise is on: first the Gaussian range noise (one float32
        standard normal per beam), then the dropout (one float32 uniform per beam).
        """
        noise = None
        if self.range_noise_std > 0.0:
            noise = rng.standard_normal(np.shape(distances), dtype=np.float32)
        ranges = self.noisy_ranges(distances, noise)
        if self.dropout_probability > 0.0:
            ranges[rng.random(ranges.shape, dtype=np.float32) < self.dropout_probability] = (
                INVALID_RANGE
            )
        return ranges

    def measure_batch(
        self, distances: FloatArray, rng: np.random.Generator, kernels: ModuleType | None = None
    ) -> np.ndarray:
        """:meth:`measure` for a batch of scans ``(N, B)`` (metres, ``inf`` = no hit), with
        the same noise model drawn more cheaply: one float32 standard normal per beam in one
        call, then the dropped beams as a ``Binomial(N * B, dropout_probability)`` count of
        distinct beams chosen uniformly (``rng.choice`` without replacement), which is the same
        independent Bernoulli dropout of every beam in distribution, in about
        ``N * B * dropout_probability`` draws instead of ``N * B``. The arithmetic runs in the
        compiled :func:`lidar_nav_envs._compiled.noisy_ranges` where ``kernels`` is given (the
        same float32 values as :meth:`noisy_ranges`, its reference).
        """
        noise = None
        if self.range_noise_std > 0.0:
            noise = rng.standard_normal(np.shape(distances), dtype=np.float32)
        if kernels is None:
            ranges = self.noisy_ranges(distances, noise)
        else:
            ranges = np.empty(np.shape(distances), dtype=np.float32)
            kernels.noisy_ranges(
                np.ascontiguousarray(distances, dtype=np.float64),
                _NO_NOISE if noise is None else noise,
                np.float32(self.range_noise_std),
                np.float32(self.min_range),
                np.float32(self.max_range),
                ranges,
            )
        if self.dropout_probability > 0.0:
            count = int(rng.binomial(ranges.size, self.dropout_probability))
            dropped = rng.choice(ranges.size, size=count, replace=False, shuffle=False)
            ranges.reshape(-1)[dropped] = INVALID_RANGE
        return ranges

    def noisy_ranges(self, distances: FloatArray, noise: np.ndarray | None) -> np.ndarray:
        """The float32 ranges of ``distances`` (metres, ``inf`` = no hit) with the standard
        normal draws ``noise`` (float32, the shape of ``distances``; ``None``: no range noise)
        scaled by ``range_noise_std`` and added, clipped to ``[min_range, max_range]``; beams
        without a valid true return are :data:`INVALID_RANGE`. No dropout."""
        ranges = np.asarray(distances).astype(np.float32)
        invalid = ~((ranges >= self.min_range) & (ranges <= self.max_range))
        if noise is not None:
            noise = noise * np.float32(self.range_noise_std)
            ranges += noise
            np.clip(ranges, self.min_range, self.max_range, out=ranges)
        ranges[invalid] = INVALID_RANGE
        return ranges


_NO_NOISE = np.zeros((0, 0), dtype=np.float32)
"""The ``noise`` argument of the compiled ``noisy_ranges`` when the range noise is off."""
