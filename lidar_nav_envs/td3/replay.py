"""Replay buffers of several seeds in one set of arrays: ``(seeds, capacity, ...)``."""

from __future__ import annotations

import numpy as np

FIELDS = ("observations", "actions", "rewards", "next_observations", "dones")


class StackedReplayBuffer:
    """A ring buffer of transitions per seed; all seeds add the same number per step.

    Actions are TD3's scaled actions; ``dones`` are terminations only (a truncated episode
    bootstraps, as stable-baselines3's ``handle_timeout_termination``). Sampling is uniform
    over each seed's stored transitions, with that seed's generator.
    """

    def __init__(self, seeds: int, capacity: int, observation_dim: int, action_dim: int) -> None:
        self.capacity = int(capacity)
        self.size = 0
        self.position = 0
        shapes = {
            "observations": (observation_dim,),
            "actions": (action_dim,),
            "rewards": (),
            "next_observations": (observation_dim,),
            "dones": (),
        }
        self.arrays = {
            name: np.zeros((seeds, self.capacity, *shape), dtype=np.float32)
            for name, shape in shapes.items()
        }

    def add(self, **transitions: np.ndarray) -> None:
        """Add ``(seeds, n, ...)`` arrays, one per name of :data:`FIELDS`."""
        n = transitions["rewards"].shape[1]
        where = (self.position + np.arange(n)) % self.capacity
        for name in FIELDS:
            self.arrays[name][:, where] = transitions[name]
        self.position = int((self.position + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(
        self, generators: list[np.random.Generator], updates: int, batch_size: int
    ) -> dict[str, np.ndarray]:
        """``(updates, seeds, batch_size, ...)`` arrays; seed ``k`` draws with ``generators[k]``."""
        if self.size == 0:
            raise ValueError("cannot sample an empty replay buffer")
        index = np.stack(
            [g.integers(0, self.size, size=(updates, batch_size)) for g in generators], axis=1
        )
        seed = np.arange(len(generators))[None, :, None]
        return {name: array[seed, index] for name, array in self.arrays.items()}

    def stored(self) -> dict[str, np.ndarray]:
        """The filled part of every array (for a checkpoint)."""
        return {name: array[:, : self.size] for name, array in self.arrays.items()}

    def restore(self, arrays: dict[str, np.ndarray], position: int) -> None:
        """Put back what :meth:`stored` gave, with the ring's write position."""
        size = arrays["rewards"].shape[1]
        if size > self.capacity:
            raise ValueError(f"a checkpoint of {size} transitions exceeds capacity {self.capacity}")
        for name in FIELDS:
            self.arrays[name][:, :size] = arrays[name]
        self.size, self.position = int(size), int(position)
