"""RangesObservation: ranges as an agent should see them (normalised, invalid beams filled)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from lidar_nav_envs.wrappers._scan import (
    ScanObservationWrapper,
    ScanTransform,
    ScanVectorObservationWrapper,
)

from lidar_nav_envs.preprocessing import INVALID_FILLS, fill_invalid_ranges
from lidar_nav_envs.sensor import LidarConfig


class _Ranges(ScanTransform):
    """The ranges transform, for :class:`RangesObservation` and :class:`RangesVectorObservation`."""

    def __init__(
        self,
        env: Any,
        *,
        normalize: bool = True,
        invalid: str = "interpolate",
        lidar: LidarConfig | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, normalize=normalize, invalid=invalid, lidar=lidar
        )
        super().__init__(env)
        if invalid not in INVALID_FILLS:
            raise ValueError(f"invalid must be one of {INVALID_FILLS}, got {invalid!r}")
        if not isinstance(normalize, bool):
            raise TypeError(f"normalize must be a bool, got {normalize!r}")
        self.lidar = lidar or self._lidar_of(env)
        if self.scan_space_in.shape[0] != self.lidar.num_beams:
            raise ValueError(
                f"the scan has {self.scan_space_in.shape[0]} beams but the lidar has "
                f"{self.lidar.num_beams}"
            )
        self.normalize = normalize
        self.invalid = invalid
        high = 1.0 if normalize else self.lidar.max_range
        self._set_output_space(
            spaces.Box(0.0, high, shape=self.scan_space_in.shape, dtype=np.float32)
        )

    def transform_scans(self, scans: np.ndarray) -> np.ndarray:
        filled = fill_invalid_ranges(scans, self.lidar, fill=self.invalid)
        if self.normalize:
            filled = filled * np.float32(1.0 / self.lidar.max_range)
        return filled.astype(np.float32, copy=False)


class RangesObservation(_Ranges, ScanObservationWrapper, gym.utils.RecordConstructorArgs):
    """Ranges normalised to ``[0, 1]`` (or in metres) with invalid beams filled.

    Args:
        env: an env whose observation is a scan (``Box``) or ``Dict(scan=..., ...)``.
        normalize: divide by the sensor's ``max_range`` (default) or keep metres.
        invalid: how beams without a valid return (``0.0``) are filled: ``"interpolate"`` (the
            average of the nearest valid beam on either side, around the circle for a 360 degree
            scan; the paper's range-VAE baseline), ``"max_range"`` (as if nothing were there)
            or ``"zero"`` (left at 0). A scan without any valid beam becomes ``max_range``
            everywhere (``"zero"``: stays 0).
        lidar: the sensor (default: the env's ``lidar`` attribute).

    Observation: ``Box(0, 1 or max_range, (num_beams,), float32)``; in a ``Dict`` the key stays
    ``"scan"``. For vector envs use :class:`RangesVectorObservation`.
    """


class RangesVectorObservation(
    _Ranges, ScanVectorObservationWrapper, gym.utils.RecordConstructorArgs
):
    """:class:`RangesObservation` for a vector env (any autoreset mode),
    all sub-envs' scans in one batch; same arguments (``lidar`` defaults to the sub-envs')."""
