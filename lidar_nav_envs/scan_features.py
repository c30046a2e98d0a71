"""Fixed maps of a scan: encoders that learn nothing, to benchmark learned encoders against.

Each follows the encoder protocol (:mod:`lidar_nav_envs.encoders`) on ``"ranges"`` input and
needs neither torch nor training, so ``--encoders lidar_nav_envs.scan_features:SectorMinimum``
works anywhere (a class is called without arguments). They are deterministic: ``std`` is zeros.

- :class:`SectorMinimum`: the nearest return in each of ``sectors`` consecutive sectors of
  near-equal size (metres).
- :class:`SectorMean`: the mean range in each sector, no-return beams at ``max_range``
  (metres): a down-sampled scan.
- :class:`RandomProjection`: a fixed Gaussian projection of the normalised scan (a random
  linear map, the same for one ``seed`` on every machine).
- :class:`ScanBlind`: the scan left out, a latent of zeros: with the goal observed, the agent
  on it sees the goal alone (the *learned scan-blind control* of an obstacle-avoidance task: a
  latent helps avoid obstacles only where its agent beats this one).

The untrained networks of the VAEs' architectures are in
:func:`lidar_nav_envs.models.untrained.untrained_range_vae` (torch).
"""

from __future__ import annotations

import numpy as np

from lidar_nav_envs._validation import check_integer, check_number

__all__ = ["RandomProjection", "ScanBlind", "SectorMean", "SectorMinimum"]

_MAX_RANGE = 10.0
"""The envs' lidar range (metres): where a beam without a valid return (``0.0``) is put."""


def _filled(ranges: np.ndarray, max_range: float) -> np.ndarray:
    """``(N, beams)`` float64 metres with no-return beams (``<= 0``) at ``max_range``."""
    ranges = np.asarray(ranges, dtype=np.float64)
    if ranges.ndim != 2:
        raise ValueError(f"expected ranges of shape (N, beams), got {ranges.shape}")
    return np.where(ranges > 0.0, np.minimum(ranges, max_range), max_range)


def _sector_starts(beams: int, sectors: int) -> np.ndarray:
    """The first beam of each of ``sectors`` consecutive sectors of near-equal size."""
    if sectors > beams:
        raise ValueError(f"{beams} beams do not fill {sectors} sectors")
    return np.linspace(0, beams, sectors + 1).round().astype(np.intp)[:-1]


class _FixedMap:
    """Shared members: ``input_kind``, ``latent_dim`` and the deterministic ``encode``."""

    input_kind = "ranges"
    latent_dim: int

    def features(self, filled: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def encode(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(mean, std)``, each float32 ``(N, latent_dim)``; ``std`` is zeros."""
        mean = self.features(_filled(inputs, self.max_range)).astype(np.float32)
        return mean, np.zeros_like(mean)


class SectorMinimum(_FixedMap):
    """The nearest return (metres) in each of ``sectors`` consecutive sectors of near-equal
    size, counter-clockwise from the first beam (the robot's rear for the envs' 360-degree
    lidar); no return counts as ``max_range`` (metres)."""

    def __init__(self, *, sectors: int = 16, max_range: float = _MAX_RANGE) -> None:
        check_integer(type(self).__name__, "sectors", sectors, low=1, high=100_000)
        check_number(
            type(self).__name__, "max_range", max_range, low=0.0, high=1e6, low_inclusive=False
        )
        self.latent_dim = sectors
        self.max_range = float(max_range)

    def features(self, filled: np.ndarray) -> np.ndarray:
        return np.minimum.reduceat(filled, _sector_starts(filled.shape[1], self.latent_dim), axis=1)


class SectorMean(SectorMinimum):
    """The mean range (metres) in each of ``sectors`` consecutive sectors of near-equal size:
    a down-sampled scan."""

    def features(self, filled: np.ndarray) -> np.ndarray:
        starts = _sector_starts(filled.shape[1], self.latent_dim)
        sizes = np.diff(np.append(starts, filled.shape[1]))
        return np.add.reduceat(filled, starts, axis=1) / sizes


class RandomProjection(_FixedMap):
    """``latent_dim`` fixed random directions of the normalised scan ``ranges / max_range``:
    ``z = (r / max_range - 0.5) @ W``, ``W`` Gaussian with variance ``1 / num_beams``, drawn
    from ``numpy.random.default_rng(seed)`` (its own generator: no global RNG is touched)."""

    def __init__(
        self,
        *,
        latent_dim: int = 16,
        num_beams: int = 1080,
        seed: int = 0,
        max_range: float = _MAX_RANGE,
    ) -> None:
        check_integer("RandomProjection", "latent_dim", latent_dim, low=1, high=100_000)
        check_integer("RandomProjection", "num_beams", num_beams, low=1, high=100_000)
        check_integer("RandomProjection", "seed", seed, low=0, high=2**63 - 1)
        check_number(
            "RandomProjection", "max_range", max_range, low=0.0, high=1e6, low_inclusive=False
        )
        self.latent_dim = latent_dim
        self.num_beams = num_beams
        self.max_range = float(max_range)
        rng = np.random.default_rng(seed)
        self._weights = rng.standard_normal((num_beams, latent_dim)) / np.sqrt(num_beams)

    def features(self, filled: np.ndarray) -> np.ndarray:
        if filled.shape[1] != self.num_beams:
            raise ValueError(
                f"RandomProjection was drawn for {self.num_beams} beams, got {filled.shape[1]}"
            )
        return (filled / self.max_range - 0.5) @ self._weights


class ScanBlind(_FixedMap):
    """A latent of ``latent_dim`` zeros, whatever the scan: what an agent learns without the
    scan (beside an observed goal)."""

    def __init__(self, *, latent_dim: int = 1) -> None:
        check_integer("ScanBlind", "latent_dim", latent_dim, low=1, high=100_000)
        self.latent_dim = latent_dim
        self.max_range = _MAX_RANGE

    def features(self, filled: np.ndarray) -> np.ndarray:
        return np.zeros((len(filled), self.latent_dim))
