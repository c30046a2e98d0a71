"""What the navigation task needs from an encoder: does it carry the target pole?

The paper's agent sees the latent and nothing else, so everything it knows about where the pole
is must pass through the encoder. Two families of figures measure that, on scans whose pole
position is known (``target_relative`` of a collected dataset, robot frame, metres):

Pole reconstruction (:func:`pole_reconstruction`)
    The decoder's output at the pole against the rest of the scene. *Pole beams* are the beams
    whose end point lies within ``radius + tolerance`` of the pole centre (:func:`pole_beams`);
    *pole pixels* the occupancy-image pixels they draw, *wall pixels* the pixels the other beams
    draw (every occupied pixel that is not a pole pixel). Scored are the scans whose pole stands
    clear of everything else (no wall pixel within ``near_distance`` of its centre). Figures:

    - ``pole_probability`` / ``wall_probability``: the decoder's expected occupancy (image VAE:
      ``sigmoid(logits)``; range VAE: its mean ranges drawn into an image, 0 or 1) averaged over
      the pole pixels / wall pixels of each scan, then over scans;
    - ``near_pole_fraction``: the fraction of scans whose *sample* of the generative model has
      an occupied pixel whose centre lies within ``near_distance`` (0.3 m) of the pole centre,
      and ``near_pole_chance``, the same fraction for the pole position of another scan of the
      split (a seeded permutation): what a decoder that ignores the pole gets by chance;
    - range models also ``pole_range_error`` / ``other_range_error``: the mean absolute error of
      the decoder's mean range on the pole beams / on the other valid beams (metres).

Pole information (:func:`pole_information`)
    A probe from the latent (posterior mean) to the pole position, scored on the test split
    (R^2 over both coordinates, RMSE in metres) *against a pole-blind baseline fit on the same
    scans*: :func:`pole_blind_features` sees the room but not the pole (the scan with the pole
    beams removed and filled from their neighbours: the bounding box and centroid of the end
    points). Where the pole is placed depends on the room (it stands clear of the walls), so the
    baseline scores well above 0; only what the latent adds to it, ``combined - baseline``, is
    information about the pole itself. Three probes, each for the baseline, the latent and
    both: ridge regression (penalty chosen on validation), k-nearest neighbours (``k`` chosen on
    validation, standardised inputs) and an MLP of the agent's size (early-stopped on
    validation; needs torch). The MLP's gain is the headline figure: it asks what the paper's
    agent, a 2 x 128 MLP on the latent, could read from it.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lidar_nav_envs.encoder_eval.probes import linear_probe, score_prediction
from lidar_nav_envs.preprocessing import (
    OccupancyImageConfig,
    fill_invalid_ranges,
    occupancy_images,
    scan_end_points,
)
from lidar_nav_envs.sensor import LidarConfig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

POLE_TOLERANCE = 0.05
"""Metres beyond the pole's radius within which a beam's end point counts as on the pole."""

NEAR_POLE_DISTANCE = 0.3
"""Metres from the pole centre within which a sampled occupied pixel counts as "at the pole"."""

POLE_RADIUS_BY_ENV = {"SimpleRoom-v0": 0.1, "ClutteredRoom-v0": 0.2 * math.sqrt(2.0)}
"""The target pole's (bounding) radius in metres per env id: SimpleRoom's 0.2 m round pole;
ClutteredRoom's largest, a 0.4 m square pole, seen corner-on."""

KNN_NEIGHBOURS = (1, 3, 5, 10, 20, 50)
"""The k-nearest-neighbour probe's candidate ``k``, chosen on the validation split."""


def pole_beams(
    ranges: ArrayLike,
    target_relative: ArrayLike,
    lidar: LidarConfig,
    *,
    radius: float,
    tolerance: float = POLE_TOLERANCE,
) -> BoolArray:
    """Beams whose end point lies within ``radius + tolerance`` of the pole centre.

    Args:
        ranges: ``(N, num_beams)`` metres; target_relative: ``(N, 2)`` pole centres in the
            robot frame (metres; NaN rows have no pole and get no pole beams).
        lidar: the sensor; radius: the pole's (bounding) radius in metres.
    """
    points, valid = scan_end_points(ranges, lidar, max_range=lidar.max_range)
    centre = np.asarray(target_relative, dtype=np.float64)[:, None, :]
    with np.errstate(invalid="ignore"):
        near = np.linalg.norm(points - centre, axis=-1) <= radius + tolerance
    return near & valid


def _masked_images(ranges: np.ndarray, keep: BoolArray, lidar, config) -> BoolArray:
    return occupancy_images(np.where(keep, ranges, 0.0), lidar, config)


def pole_pixels(
    ranges: ArrayLike, pole: BoolArray, lidar: LidarConfig, config: OccupancyImageConfig
) -> tuple[BoolArray, BoolArray]:
    """``(pole_pixels, wall_pixels)``, bool ``(N, H, W)``: the pixels the pole beams draw, and
    every other occupied pixel of the true image."""
    r = np.asarray(ranges, dtype=np.float64)
    on_pole = _masked_images(r, pole, lidar, config)
    rest = _masked_images(r, ~pole, lidar, config) & ~on_pole
    return on_pole, rest


def _pixel_window(config: OccupancyImageConfig, distance: float) -> tuple[np.ndarray, np.ndarray]:
    reach = math.ceil(distance / config.resolution) + 1
    offsets = np.arange(-reach, reach + 1)
    return np.meshgrid(offsets, offsets, indexing="ij")


def near_point_occupied(
    images: BoolArray, points: ArrayLike, config: OccupancyImageConfig, distance: float
) -> BoolArray:
    """Per image, whether any occupied pixel's centre lies within ``distance`` metres of the
    robot-frame point ``points[i]`` (``(N, 2)``; NaN rows give False)."""
    images = np.asarray(images, dtype=bool)
    p = np.asarray(points, dtype=np.float64)
    size, res = config.size, config.resolution
    d_row, d_col = _pixel_window(config, distance)
    finite = np.isfinite(p).all(axis=1)
    safe = np.where(finite[:, None], p, 0.0)
    row0 = np.floor(size / 2 - safe[:, 0] / res).astype(int)
    col0 = np.floor(size / 2 - safe[:, 1] / res).astype(int)
    rows = row0[:, None, None] + d_row
    cols = col0[:, None, None] + d_col
    x = (size / 2 - rows - 0.5) * res
    y = (size / 2 - cols - 0.5) * res
    inside = (rows >= 0) & (rows < size) & (cols >= 0) & (cols < size)
    close = np.hypot(x - safe[:, 0, None, None], y - safe[:, 1, None, None]) <= distance
    n = np.arange(len(images))[:, None, None]
    hit = images[n, np.clip(rows, 0, size - 1), np.clip(cols, 0, size - 1)] & inside & close
    return hit.reshape(len(images), -1).any(axis=1) & finite


@dataclass(frozen=True)
class PoleReconstruction:
    """How a decoder reconstructs the target pole (see the module docstring).

    Attributes:
        pole_probability, wall_probability: mean expected occupancy at pole / wall pixels.
        near_pole_fraction: scans whose sample has an occupied pixel within
            ``near_distance`` of the pole centre; near_pole_chance: the same at another scan's
            pole position (the pole-blind level).
        pole_range_error, other_range_error: metres, range models only (NaN otherwise).
        scans: the scans scored: those with pole pixels whose pole stands clear of the rest of
            the scene (no other occupied pixel within ``near_distance`` of its centre, so that
            "a sampled pixel near the pole" can only be the pole).
        near_distance: metres.
    """

    pole_probability: float
    wall_probability: float
    near_pole_fraction: float
    near_pole_chance: float
    pole_range_error: float
    other_range_error: float
    scans: int
    near_distance: float = NEAR_POLE_DISTANCE


class PoleReconstructionAccumulator:
    """Sums for :class:`PoleReconstruction` over batches of test scans."""

    def __init__(
        self,
        lidar: LidarConfig,
        config: OccupancyImageConfig,
        *,
        radius: float,
        near_distance: float = NEAR_POLE_DISTANCE,
    ) -> None:
        self.lidar, self.config, self.radius = lidar, config, float(radius)
        self.near_distance = float(near_distance)
        self._sums = np.zeros(6)  # pole p, wall p, near, chance, pole err, other err
        self._counts = np.zeros(3, dtype=np.int64)  # scans, pole beams, other beams

    def add(
        self,
        ranges: ArrayLike,
        target_relative: ArrayLike,
        chance_targets: ArrayLike,
        expected: ArrayLike,
        samples: ArrayLike,
        reconstructed_ranges: ArrayLike | None = None,
    ) -> None:
        """One batch: true ranges ``(N, B)``, pole centres ``(N, 2)``, the control positions
        ``(N, 2)``, the expected images ``(N, H, W)`` in [0, 1], the sampled images (bool) and,
        for range models, the decoder's mean ranges ``(N, B)`` in metres."""
        r = np.asarray(ranges, dtype=np.float64)
        pole = pole_beams(r, target_relative, self.lidar, radius=self.radius)
        on_pole, walls = pole_pixels(r, pole, self.lidar, self.config)
        targets_all = np.asarray(target_relative, dtype=np.float64)
        has = on_pole.reshape(len(r), -1).any(axis=1) & walls.reshape(len(r), -1).any(axis=1)
        has &= ~near_point_occupied(walls, targets_all, self.config, self.near_distance)
        if not has.any():
            return
        e = np.asarray(expected, dtype=np.float64)[has]
        s = np.asarray(samples, dtype=bool)[has]
        on_pole, walls = on_pole[has], walls[has]
        per_scan = lambda mask: (e * mask).sum(axis=(1, 2)) / mask.sum(axis=(1, 2))  # noqa: E731
        targets = targets_all[has]
        chance = np.asarray(chance_targets, dtype=np.float64)[has]
        self._sums[0] += per_scan(on_pole).sum()
        self._sums[1] += per_scan(walls).sum()
        self._sums[2] += near_point_occupied(s, targets, self.config, self.near_distance).sum()
        self._sums[3] += near_point_occupied(s, chance, self.config, self.near_distance).sum()
        self._counts[0] += int(has.sum())
        if reconstructed_ranges is not None:
            error = np.abs(np.asarray(reconstructed_ranges, dtype=np.float64) - r)[has]
            valid = (r[has] > 0) & (r[has] <= self.lidar.max_range)
            self._sums[4] += error[pole[has]].sum()
            self._sums[5] += error[valid & ~pole[has]].sum()
            self._counts[1] += int(pole[has].sum())
            self._counts[2] += int((valid & ~pole[has]).sum())

    def result(self) -> PoleReconstruction:
        scans = int(self._counts[0])
        mean = lambda i, n: float(self._sums[i] / n) if n else math.nan  # noqa: E731
        return PoleReconstruction(
            pole_probability=mean(0, scans),
            wall_probability=mean(1, scans),
            near_pole_fraction=mean(2, scans),
            near_pole_chance=mean(3, scans),
            pole_range_error=mean(4, int(self._counts[1])),
            other_range_error=mean(5, int(self._counts[2])),
            scans=scans,
            near_distance=self.near_distance,
        )


def pole_blind_features(ranges: ArrayLike, pole: BoolArray, lidar: LidarConfig) -> FloatArray:
    """Room-geometry features that cannot see the pole, ``(N, 6)`` metres, robot frame.

    The pole beams are removed (made invalid, then filled from their neighbours, so the wall
    behind the pole takes their place); from that scan: the bounding box of the end points
    (min x, max x, min y, max y) and their centroid (x, y). In a rectangular room these place
    the room around the robot, which is all a pole-blind observer can know of where the pole
    may stand. (A longer vector, e.g. ranges pooled into sectors, scored *worse* on held-out
    scans: more features to overfit, no more about the pole.)
    """
    r = np.where(pole, 0.0, np.asarray(ranges, dtype=np.float64))
    filled = fill_invalid_ranges(r, lidar).astype(np.float64)
    points, valid = scan_end_points(filled, lidar, max_range=lidar.max_range)
    xy = np.where(valid[..., None], points, np.nan)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: scans without a return
        box = np.stack(
            [np.nanmin(xy[..., 0], 1), np.nanmax(xy[..., 0], 1),
             np.nanmin(xy[..., 1], 1), np.nanmax(xy[..., 1], 1)], axis=1,
        )  # fmt: skip
        centroid = np.nanmean(xy, axis=1)
    return np.nan_to_num(np.concatenate([box, centroid], axis=1), nan=0.0)


@dataclass(frozen=True)
class ProbeScore:
    """One probe's test score: ``r2`` over both coordinates, ``rmse`` in metres, and the
    hyper-parameter chosen on validation (ridge ``lambda`` or k-NN ``k``)."""

    r2: float
    rmse: float
    chosen: float
    n_train: int
    n_test: int


@dataclass(frozen=True)
class PoleInformation:
    """The pole position from the latent against the pole-blind baseline, per probe kind.

    Attributes:
        ridge, knn, mlp: ``{"baseline": ProbeScore, "latent": ..., "combined": ...}``
            (combined: latent and baseline features side by side). ``mlp`` is empty without
            torch.
    """

    ridge: Mapping[str, ProbeScore]
    knn: Mapping[str, ProbeScore]
    mlp: Mapping[str, ProbeScore]

    PROBES: ClassVar[tuple[str, ...]] = ("ridge", "knn", "mlp")

    def as_dict(self) -> dict[str, Any]:
        """JSON-able: per probe kind its scores and its gain."""
        return {
            kind: {
                **{name: asdict(score) for name, score in getattr(self, kind).items()},
                "gain": self.gain(kind),
            }
            for kind in self.PROBES
            if getattr(self, kind)
        }

    def gain(self, kind: str = "mlp") -> float:
        """``R^2(combined) - R^2(baseline)``: what the latent adds about the pole (NaN when
        that probe did not run)."""
        scores = getattr(self, kind)
        if "combined" not in scores or "baseline" not in scores:
            return math.nan
        return float(scores["combined"].r2 - scores["baseline"].r2)


def _standardise(train: np.ndarray, *others: np.ndarray) -> list[np.ndarray]:
    mean, scale = train.mean(axis=0), train.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    return [((x - mean) / scale).astype(np.float32) for x in (train, *others)]


def _knn_predict(
    train_x, train_y, query, ks: Sequence[int], chunk: int = 1024
) -> dict[int, np.ndarray]:
    """Mean target of the ``k`` nearest training rows (Euclidean), for every ``k`` in ``ks``."""
    kmax = min(max(ks), len(train_x))
    out = {k: np.empty((len(query), train_y.shape[1])) for k in ks}
    train_sq = np.square(train_x).sum(axis=1)
    for first in range(0, len(query), chunk):
        q = query[first : first + chunk]
        d = train_sq[None, :] - 2.0 * q @ train_x.T
        nearest = np.argpartition(d, kmax - 1, axis=1)[:, :kmax]
        order = np.take_along_axis(d, nearest, axis=1).argsort(axis=1)
        nearest = np.take_along_axis(nearest, order, axis=1)
        for k in ks:
            out[k][first : first + chunk] = train_y[nearest[:, : min(k, kmax)]].mean(axis=1)
    return out


def knn_probe(
    train_x,
    train_y,
    val_x,
    val_y,
    test_x,
    test_y,
    *,
    neighbours: Sequence[int] = KNN_NEIGHBOURS,
    blocks: Sequence[int] | None = None,
) -> ProbeScore:
    """k-nearest-neighbour regression on standardised inputs, ``k`` chosen on validation.

    ``blocks``: sizes of consecutive feature groups (e.g. latent, then baseline) that count
    equally in the distance: each group's standardised features are divided by the square root
    of its size (default: one group).
    """
    tx, vx, sx = _standardise(
        np.asarray(train_x, float), np.asarray(val_x, float), np.asarray(test_x, float)
    )
    if blocks is not None:
        scale = np.concatenate([np.full(b, 1.0 / math.sqrt(b)) for b in blocks]).astype(np.float32)
        tx, vx, sx = tx * scale, vx * scale, sx * scale
    ty = np.asarray(train_y, float)
    on_val = _knn_predict(tx, ty, vx, neighbours)
    errors = {k: float(np.mean(np.square(p - val_y).sum(axis=1))) for k, p in on_val.items()}
    k = min(errors, key=errors.get)
    r2, rmse = score_prediction(np.asarray(test_y, float), _knn_predict(tx, ty, sx, [k])[k])
    return ProbeScore(r2, rmse, float(k), len(tx), len(sx))


def ridge_probe(train_x, train_y, val_x, val_y, test_x, test_y) -> ProbeScore:
    """The benchmark's ridge probe (penalty chosen on validation) as a :class:`ProbeScore`."""
    result = linear_probe(train_x, train_y, test_x, test_y, validation=(val_x, val_y))
    return ProbeScore(result.r2, result.rmse, result.ridge_lambda, result.n_train, result.n_test)


MLP_HIDDEN = (128, 128)
"""The MLP probe's hidden layers: the paper's agent networks (two dense layers of 128)."""

MLP_EPOCHS = 100
"""Passes over the training rows; the weights of the best validation epoch are kept."""


def mlp_probe(
    train_x, train_y, val_x, val_y, test_x, test_y, *, seed: int = 0, epochs: int = MLP_EPOCHS
) -> ProbeScore:
    """An MLP of the agent's size (:data:`MLP_HIDDEN`, ReLU) from standardised inputs to the
    target, trained with Adam (lr 1e-3, batch 256, squared error) on train; the epoch with the
    smallest validation error is kept (``chosen``), scored on test. Needs torch.

    This is the probe that asks what the paper's agent could read from the latent: the pole
    position may be in the latent without being a linear function of it (e.g. stored as a beam
    angle and a range), where ridge and k-NN (whose distances the room's features dominate)
    see nothing.
    """
    import torch

    arrays = (np.asarray(a, dtype=np.float64) for a in (train_x, val_x, test_x))
    tx, vx, sx = (torch.from_numpy(a) for a in _standardise(*arrays))
    ty = torch.from_numpy(np.asarray(train_y, np.float32))
    vy = torch.from_numpy(np.asarray(val_y, np.float32))
    generator = torch.Generator().manual_seed(int(seed))
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        layers: list[torch.nn.Module] = []
        width = tx.shape[1]
        for hidden in MLP_HIDDEN:
            layers += [torch.nn.Linear(width, hidden), torch.nn.ReLU()]
            width = hidden
        net = torch.nn.Sequential(*layers, torch.nn.Linear(width, ty.shape[1]))
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3)
    best, best_epoch, best_state = math.inf, 0, None
    for epoch in range(epochs):
        order = torch.randperm(len(tx), generator=generator)
        for first in range(0, len(tx), 256):
            rows = order[first : first + 256]
            loss = (net(tx[rows]) - ty[rows]).square().sum(dim=1).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        with torch.no_grad():
            error = float((net(vx) - vy).square().sum(dim=1).mean())
        if error < best:
            best, best_epoch = error, epoch + 1
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
    net.load_state_dict(best_state)
    with torch.no_grad():
        prediction = net(sx).numpy().astype(np.float64)
    r2, rmse = score_prediction(np.asarray(test_y, float), prediction)
    return ProbeScore(r2, rmse, float(best_epoch), len(tx), len(sx))


POLE_INPUTS: tuple[str, ...] = ("baseline", "latent", "combined")
"""What each pole probe reads: the pole-blind room, the latent, and both side by side."""


def _torch_available() -> bool:
    try:
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


def _input_scores(
    x: Mapping[str, np.ndarray],
    y: Mapping[str, np.ndarray],
    kinds: Sequence[str],
    *,
    subset: np.ndarray,
    mlp_seed: int | None,
    blocks: Sequence[int] | None = None,
) -> dict[str, ProbeScore]:
    """``{kind: ProbeScore}`` of one probe input (``x``/``y``: train, validation, test)."""
    data = [a for split in ("train", "validation", "test") for a in (x[split], y[split])]
    scores = {}
    if "ridge" in kinds:
        scores["ridge"] = ridge_probe(*data)
    if "knn" in kinds:
        train = (x["train"][subset], y["train"][subset])
        scores["knn"] = knn_probe(*train, *data[2:], blocks=blocks)
    if "mlp" in kinds and mlp_seed is not None:
        scores["mlp"] = mlp_probe(*data, seed=mlp_seed)
    return scores


def _probe_draws(
    n_train: int, knn_train_scans: int, rng: np.random.Generator
) -> tuple[np.ndarray, dict[str, int | None]]:
    """The k-NN probe's training subset and each input's MLP seed (``None`` without torch),
    drawn in one fixed order, so that any part of the probes scores as in the whole."""
    subset = rng.permutation(n_train)[:knn_train_scans]
    available = _torch_available()
    seeds = {name: int(rng.integers(2**31)) if available else None for name in POLE_INPUTS}
    return subset, seeds


def _pole_rows(
    inputs: Mapping[str, Mapping[str, ArrayLike]], targets: Mapping[str, ArrayLike]
) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, np.ndarray]]:
    splits = ("train", "validation", "test")
    keep = {s: np.isfinite(np.asarray(targets[s], float)).all(axis=1) for s in splits}
    y = {s: np.asarray(targets[s], float)[keep[s]] for s in splits}
    x = {
        name: {s: np.asarray(features[s], float)[keep[s]] for s in splits}
        for name, features in inputs.items()
    }
    return x, y


def pole_baseline_scores(
    baselines: Mapping[str, ArrayLike],
    targets: Mapping[str, ArrayLike],
    *,
    kinds: Sequence[str] = PoleInformation.PROBES,
    knn_train_scans: int = 10_000,
    rng: np.random.Generator,
) -> dict[str, ProbeScore]:
    """The pole-blind baseline's probe scores alone, as :func:`pole_information` scores them
    with the same ``rng`` state: they depend on the dataset only, so a run with several
    encoders scores them once and passes them as its ``baseline_scores``."""
    x, y = _pole_rows({"baseline": baselines}, targets)
    subset, mlp_seeds = _probe_draws(len(y["train"]), knn_train_scans, rng)
    return _input_scores(x["baseline"], y, kinds, subset=subset, mlp_seed=mlp_seeds["baseline"])


def pole_information(
    latents: Mapping[str, ArrayLike],
    baselines: Mapping[str, ArrayLike],
    targets: Mapping[str, ArrayLike],
    *,
    kinds: Sequence[str] = PoleInformation.PROBES,
    inputs: Sequence[str] = POLE_INPUTS,
    baseline_scores: Mapping[str, ProbeScore] | None = None,
    knn_train_scans: int = 10_000,
    rng: np.random.Generator,
) -> PoleInformation:
    """Probe the pole position from latents, the pole-blind baseline and both.

    Each mapping holds the ``"train"``, ``"validation"`` and ``"test"`` split (rows: scans; the
    targets ``(n, 2)`` metres, robot frame; rows with a NaN target are left out). The k-NN probe
    keeps at most ``knn_train_scans`` training rows (a draw from ``rng``).

    ``kinds`` (of ``ridge``, ``knn``, ``mlp``) and ``inputs`` (of :data:`POLE_INPUTS`) choose
    which probes run (a gain needs ``baseline`` and ``combined``); ``baseline_scores``
    (:func:`pole_baseline_scores` of the same ``rng`` state) stand in for the baseline's of
    their kinds (the others are scored here). Each probe scores the same whichever others run.
    """
    unknown = sorted(set(kinds) - set(PoleInformation.PROBES)) + sorted(
        set(inputs) - set(POLE_INPUTS)
    )
    if unknown:
        raise ValueError(f"unknown pole probe kinds or inputs: {', '.join(unknown)}")
    x, y = _pole_rows(
        {"baseline": baselines, "latent": latents, "combined": _side_by_side(latents, baselines)},
        targets,
    )
    subset, mlp_seeds = _probe_draws(len(y["train"]), knn_train_scans, rng)
    found: dict[str, dict[str, ProbeScore]] = {kind: {} for kind in PoleInformation.PROBES}
    for name in POLE_INPUTS:
        if name not in inputs:
            continue
        known = dict(baseline_scores or {}) if name == "baseline" else {}
        blocks = None
        if name == "combined":
            blocks = [x["latent"]["train"].shape[1], x["baseline"]["train"].shape[1]]
        scores = {k: known[k] for k in kinds if k in known}
        scores |= _input_scores(
            x[name], y, [k for k in kinds if k not in known], subset=subset,
            mlp_seed=mlp_seeds[name], blocks=blocks,
        )  # fmt: skip
        for kind, score in scores.items():
            found[kind][name] = score
    return PoleInformation(**found)


def _side_by_side(
    latents: Mapping[str, ArrayLike], baselines: Mapping[str, ArrayLike]
) -> dict[str, np.ndarray]:
    return {
        s: np.concatenate([np.asarray(latents[s], float), np.asarray(baselines[s], float)], axis=1)
        for s in ("train", "validation", "test")
    }
