"""The dataset a benchmark scores: its folder, and its train, validation and test splits."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from lidar_nav_envs import seeds
from lidar_nav_envs.datasets import PRESETS, DatasetError, ScanDataset, load_split, read_manifest

SPLIT_STREAM_PARTS = {"train": 0, "validation": 1, "test": 2}
"""The split's part of the seed stream :data:`~lidar_nav_envs.seeds.BENCHMARK_SUBSET`."""


def resolve_dataset(spec: str | os.PathLike) -> Path:
    """A dataset folder from a path or a preset name.

    An existing path is used as it is; ``"simple"`` or ``"cluttered"`` (the presets of
    :mod:`lidar_nav_envs.datasets`) that is not a path means ``data/<name>`` relative to the
    working directory.

    Raises:
        DatasetError: a preset's folder holds no dataset (the message says how to collect it).
    """
    path = Path(spec)
    if path.exists() or str(spec) not in PRESETS:
        return path
    folder = Path("data") / str(spec)
    if not (folder / "manifest.json").exists():
        raise DatasetError(
            f"dataset {str(spec)!r} means the preset's folder {folder} (relative to "
            f"{Path.cwd()}), which holds no dataset; collect it first: "
            f"lidar-nav collect --preset {spec} --out {folder}"
        )
    return folder


def subset(dataset: ScanDataset, max_scans: int | None, seed: int) -> ScanDataset:
    """At most ``max_scans`` scans of a split: a seeded random subset, kept in scan order."""
    if max_scans is None or len(dataset) <= max_scans:
        return dataset
    rng = seeds.stream(seed, seeds.BENCHMARK_SUBSET, SPLIT_STREAM_PARTS[dataset.split])
    index = np.sort(rng.choice(len(dataset), size=max_scans, replace=False))
    return replace(
        dataset,
        ranges=dataset.ranges[index],
        poses=dataset.poses[index],
        target_relative=dataset.target_relative[index],
        room=dataset.room[index],
        trajectory=dataset.trajectory[index],
        step=dataset.step[index],
    )


@dataclass(frozen=True, eq=False)
class Splits:
    """The splits a benchmark scores (each cut to ``max_scans`` where asked).

    Attributes:
        folder: the dataset folder.
        train: fits the probes; validation: chooses their ridge strength (``None`` when the
            dataset has none); test: scores everything.
    """

    folder: Path
    train: ScanDataset
    validation: ScanDataset | None
    test: ScanDataset

    def named(self) -> Iterator[tuple[str, ScanDataset]]:
        """``(name, split)`` of the splits there are: train, validation (if any), test."""
        yield "train", self.train
        if self.validation is not None:
            yield "validation", self.validation
        yield "test", self.test


def load_splits(folder: Path, max_scans: int | None, seed: int) -> Splits:
    """The train, validation (where the manifest has one) and test splits of ``folder``.

    Raises:
        DatasetError: the dataset is missing, damaged, or lacks a train or test split.
    """
    manifest = read_manifest(folder)
    test = load_split(folder, "test")
    train = load_split(folder, "train")
    validation = load_split(folder, "validation") if manifest["splits"].get("validation") else None
    return Splits(
        folder=folder,
        train=subset(train, max_scans, seed),
        validation=None if validation is None else subset(validation, max_scans, seed),
        test=subset(test, max_scans, seed),
    )


__all__ = ["SPLIT_STREAM_PARTS", "Splits", "load_splits", "resolve_dataset", "subset"]
