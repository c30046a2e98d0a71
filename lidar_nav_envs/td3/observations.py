"""Observations of many envs -> one flat float32 matrix, encoding all scans in one batch."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ObservationBatcher:
    """Flattens a batch of env observations into the networks' input ``(n, features)``.

    A ``Box`` observation is flattened; a ``Dict`` is the concatenation of its flattened
    entries in key order (as stable-baselines3's ``CombinedExtractor``). With an ``encoder``,
    the ``"scan"`` entry (or the whole ``Box`` scan) becomes the encoder's posterior mean: the
    scans of all envs given in one call are encoded in one batch.

    Args:
        space: one env's observation space.
        encoder: ``None``, or anything :class:`~lidar_nav_envs.wrappers.LatentPipeline`
            takes (a bundled name, ``"module:attribute"``, an encoder object).
        lidar: the sensor that made the scans (needed with an encoder).
        precision: the encoder's (``"fp32"``; ``"bf16"`` only pays off on CPUs with AMX).
    """

    def __init__(
        self,
        space: gym.Space,
        *,
        encoder: Any = None,
        lidar: Any = None,
        precision: str = "fp32",
    ) -> None:
        self.pipeline = None
        if isinstance(space, spaces.Dict):
            self.keys: tuple[str, ...] | None = tuple(space.spaces)
            entries = dict(space.spaces)
        elif isinstance(space, spaces.Box):
            self.keys = None
            entries = {"scan": space}
        else:
            raise TypeError(
                f"the TD3 engine takes Box or Dict observations, not {type(space).__name__}"
            )
        if encoder is not None:
            if "scan" not in entries:
                raise ValueError(
                    "an encoder needs scan observations (observation='scan'); the env "
                    f"observes {sorted(entries)}"
                )
            from lidar_nav_envs.wrappers import LatentPipeline

            self.pipeline = LatentPipeline(encoder, lidar, "mean", precision)
            entries["scan"] = self.pipeline.space
        for key, entry in entries.items():
            if not isinstance(entry, spaces.Box):
                raise TypeError(f"observation entry {key!r} is {entry}, not a Box")
        self.features = int(sum(np.prod(entries[k].shape) for k in entries))
        self.encode_seconds = 0.0
        self._rng = np.random.default_rng(0)  # unused: the posterior mean draws nothing

    def __call__(self, observations: Sequence[Any]) -> np.ndarray:
        """``len(observations)`` env observations -> ``(n, features)`` float32."""
        if self.keys is None:
            columns = {"scan": np.stack([np.asarray(o) for o in observations])}
        else:
            columns = {k: np.stack([np.asarray(o[k]) for o in observations]) for k in self.keys}
        if self.pipeline is not None:
            import time

            start = time.perf_counter()
            columns["scan"] = self.pipeline(columns["scan"], self._rng)
            self.encode_seconds += time.perf_counter() - start
        n = len(observations)
        return np.concatenate(
            [np.asarray(c, dtype=np.float32).reshape(n, -1) for c in columns.values()], axis=1
        )
