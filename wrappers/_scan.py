"""The base of every observation wrapper here: transform the scan, pass the rest through."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces


def split_scan_space(space: gym.Space, wrapper: str) -> tuple[spaces.Box, dict[str, gym.Space]]:
    """The scan ``Box`` of a plain scan or ``Dict(scan=..., ...)`` space, and the other entries.

    Raises ``TypeError`` naming the wrapper and the space for anything else.
    """
    if isinstance(space, spaces.Box):
        scan, others = space, {}
    elif isinstance(space, spaces.Dict) and isinstance(space.spaces.get("scan"), spaces.Box):
        scan = space["scan"]
        others = {k: v for k, v in space.spaces.items() if k != "scan"}
    else:
        raise TypeError(
            f"{wrapper} needs a scan observation: a 1-D Box of ranges, or a Dict with a 'scan' "
            f"Box (apply it to the env's own observation, before other wrappers); got {space}"
        )
    if len(scan.shape) != 1:
        raise TypeError(f"{wrapper} needs a 1-D scan of ranges, got a Box of shape {scan.shape}")
    return scan, others


def env_lidar(env: gym.Env, wrapper: str):
    """The :class:`~lidar_nav_envs.sensor.LidarConfig` of the env under ``env``."""
    lidar = getattr(env.unwrapped, "lidar", None)
    if lidar is None:
        raise TypeError(
            f"{wrapper} needs the sensor's LidarConfig: the env has no `lidar` attribute; pass "
            "lidar=LidarConfig(...) explicitly"
        )
    return lidar


class ScanObservationWrapper(gym.ObservationWrapper):
    """Replace the scan of a plain or ``Dict`` observation by ``transform_scans(scan)``.

    In a ``Dict`` observation the scan's key becomes :attr:`output_key` and every other entry
    (e.g. ``"goal"``) passes through unchanged. Subclasses set ``self.scan_space_out`` in
    ``__init__`` (after calling this one) and implement :meth:`transform_scans` on a batch.
    """

    output_key: ClassVar[str] = "scan"

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.scan_space_in, self._others = split_scan_space(
            env.observation_space, type(self).__name__
        )
        self._is_dict = isinstance(env.observation_space, spaces.Dict)

    def _set_output_space(self, scan_space: spaces.Box) -> None:
        if self._is_dict:
            self.observation_space = spaces.Dict({self.output_key: scan_space, **self._others})
        else:
            self.observation_space = scan_space

    def transform_scans(self, scans: np.ndarray) -> np.ndarray:
        """``(N, num_beams)`` scans -> ``(N, *scan_space_out.shape)``."""
        raise NotImplementedError

    def observation(self, observation: Any) -> Any:
        if not self._is_dict:
            return self.transform_scans(observation[None])[0]
        out = {k: v for k, v in observation.items() if k != "scan"}
        out[self.output_key] = self.transform_scans(observation["scan"][None])[0]
        return out
