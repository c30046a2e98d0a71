"""The base of every observation wrapper here: transform the scan, pass the rest through.

One :class:`ScanTransform` per observation; :class:`ScanObservationWrapper` applies it to one
env, :class:`ScanVectorObservationWrapper` to a vector env's batch. :class:`BatchObservationWrapper`
is the vector wrappers' base (gymnasium's ``VectorObservationWrapper``, ``SAME_STEP`` autoreset
included).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space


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


def vector_env_lidar(env: Any, wrapper: str):
    """The sub-envs' ``lidar`` of a gymnasium or stable-baselines3 vector env."""
    lidar = getattr(getattr(env, "unwrapped", None), "lidar", None)  # a native vector env's
    if lidar is not None:
        return lidar
    try:
        return env.get_attr("lidar")[0]
    except AttributeError as error:
        raise TypeError(f"{wrapper}: the sub-envs have no `lidar`; pass lidar=") from error


class ScanTransform:
    """The scan -> observation part that a single-env wrapper and its vector form share.

    In a ``Dict`` observation the scan's key becomes :attr:`output_key` and every other entry
    (e.g. ``"goal"``) passes through unchanged. Subclasses implement :meth:`transform_scans` on
    a batch and set the output space with ``_set_output_space`` in ``__init__``.
    """

    output_key: ClassVar[str] = "scan"

    def _split_input(self, space: gym.Space) -> None:
        self.scan_space_in, self._others = split_scan_space(space, type(self).__name__)
        self._is_dict = isinstance(space, spaces.Dict)

    def _single_space(self, scan_space: spaces.Box) -> gym.Space:
        if self._is_dict:
            space = spaces.Dict({self.output_key: scan_space, **self._others})
            self._keys = tuple(space.spaces)  # gymnasium's Dict sorts them
            return space
        return scan_space

    def _in_space_order(self, out: dict[str, Any]) -> dict[str, Any]:
        """``out`` with the output space's key order (the env's and the vector env's)."""
        return {key: out[key] for key in self._keys}

    def transform_scans(self, scans: np.ndarray) -> np.ndarray:
        """``(N, num_beams)`` scans -> ``(N, *scan_space_out.shape)``."""
        raise NotImplementedError

    def transform_batch(self, observations: Any) -> Any:
        """A batch of observations (scans ``(N, num_beams)`` or a dict of batches)."""
        if not self._is_dict:
            return self.transform_scans(observations)
        out = {k: v for k, v in observations.items() if k != "scan"}
        out[self.output_key] = self.transform_scans(observations["scan"])
        return self._in_space_order(out)


class ScanObservationWrapper(ScanTransform, gym.ObservationWrapper):
    """Replace the scan of a plain or ``Dict`` observation of one env by its transform."""

    def __init__(self, env: gym.Env) -> None:
        gym.ObservationWrapper.__init__(self, env)
        self._split_input(env.observation_space)

    def _lidar_of(self, env: gym.Env):
        return env_lidar(env, type(self).__name__)

    def _set_output_space(self, scan_space: spaces.Box) -> None:
        self.observation_space = self._single_space(scan_space)

    def observation(self, observation: Any) -> Any:
        if not self._is_dict:
            return self.transform_scans(observation[None])[0]
        out = {k: v for k, v in observation.items() if k != "scan"}
        out[self.output_key] = self.transform_scans(observation["scan"][None])[0]
        return self._in_space_order(out)


class BatchObservationWrapper(gym.vector.VectorWrapper):
    """gymnasium's ``VectorObservationWrapper`` for every autoreset mode: :meth:`observations`
    transforms the batch of each ``reset`` and ``step``; with ``SAME_STEP`` autoreset the ended
    sub-envs' last observations (``info["final_obs"]``) too, in one more batch."""

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        super().__init__(env)
        self._same_step = env.metadata.get("autoreset_mode") is AutoresetMode.SAME_STEP

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        return self.observations(observations), infos

    def step(self, actions: Any):
        observations, rewards, terminated, truncated, infos = self.env.step(actions)
        if self._same_step and "final_obs" in infos:
            infos = {**infos, "final_obs": self._final_observations(infos)}
        return self.observations(observations), rewards, terminated, truncated, infos

    def _final_observations(self, infos: dict[str, Any]) -> np.ndarray:
        rows = np.flatnonzero(infos["_final_obs"])
        ended = [infos["final_obs"][i] for i in rows]
        if isinstance(ended[0], dict):
            batch = self.observations({k: np.stack([o[k] for o in ended]) for k in ended[0]})
            single = [{k: v[j] for k, v in batch.items()} for j in range(len(rows))]
        else:
            single = list(self.observations(np.stack(ended)))
        out = np.full(self.num_envs, None, dtype=object)
        for i, observation in zip(rows, single, strict=True):
            out[i] = observation
        return out

    def observations(self, observations: Any) -> Any:
        """A batch of the wrapped env's observations -> this wrapper's."""
        raise NotImplementedError


class ScanVectorObservationWrapper(ScanTransform, BatchObservationWrapper):
    """The same for a vector env: all sub-envs' scans transformed in one batch per step."""

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        BatchObservationWrapper.__init__(self, env)
        self._split_input(env.single_observation_space)

    def _lidar_of(self, env: gym.vector.VectorEnv):
        return vector_env_lidar(env, type(self).__name__)

    def _set_output_space(self, scan_space: spaces.Box) -> None:
        self.single_observation_space = self._single_space(scan_space)
        self.observation_space = batch_space(self.single_observation_space, self.env.num_envs)

    def observations(self, observations: Any) -> Any:
        return self.transform_batch(observations)
