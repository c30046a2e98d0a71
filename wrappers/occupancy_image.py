"""OccupancyImageObservation: the paper's local binary occupancy image."""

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

from lidar_nav_envs.preprocessing import ImageDrawer, OccupancyImageConfig
from lidar_nav_envs.sensor import LidarConfig


class _OccupancyImage(ScanTransform):
    """The image transform, for :class:`OccupancyImageObservation` and its vector form."""

    output_key = "image"

    def __init__(
        self,
        env: Any,
        *,
        config: OccupancyImageConfig | None = None,
        lidar: LidarConfig | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, config=config, lidar=lidar)
        super().__init__(env)
        self.config = config or OccupancyImageConfig()
        if not isinstance(self.config, OccupancyImageConfig):
            raise TypeError(f"config must be an OccupancyImageConfig, got {type(config).__name__}")
        self.lidar = lidar or self._lidar_of(env)
        size = self.config.size
        self._draw = ImageDrawer(self.lidar, self.config)
        self._image_shape = (1, size, size)
        self._set_output_space(spaces.Box(0, 255, shape=self._image_shape, dtype=np.uint8))

    def transform_scans(self, scans: np.ndarray) -> np.ndarray:
        if scans.ndim != 2 or scans.shape[1] != self.lidar.num_beams:
            raise ValueError(f"expected scans of {self.lidar.num_beams} beams, got {scans.shape}")
        images = np.zeros((len(scans), *self._image_shape), dtype=np.uint8)
        self._draw(scans, images[:, 0])
        return images


class OccupancyImageObservation(
    _OccupancyImage, ScanObservationWrapper, gym.utils.RecordConstructorArgs
):
    """The scan drawn into an egocentric occupancy image (see :mod:`lidar_nav_envs.preprocessing`).

    Args:
        env: an env whose observation is a scan (``Box``) or ``Dict(scan=..., ...)``.
        config: image size, extent and range (default: the paper's 320 x 320 px over
            20 m x 20 m, 6.25 cm per pixel, 10 m range).
        lidar: the sensor (default: the env's ``lidar`` attribute).

    Observation: ``Box(0, 255, (1, size, size), uint8)``, channel-first, 255 = occupied, robot at
    the centre facing up (row 0), its left towards column 0: what stable-baselines3's
    ``CnnPolicy`` takes as it is. In a ``Dict`` the key becomes ``"image"``. For vector envs
    use :class:`OccupancyImageVectorObservation`.
    """


class OccupancyImageVectorObservation(
    _OccupancyImage, ScanVectorObservationWrapper, gym.utils.RecordConstructorArgs
):
    """:class:`OccupancyImageObservation` for a vector env (any autoreset
    mode), all sub-envs' images drawn in one batch; same arguments."""
