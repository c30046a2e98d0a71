"""The dataset folder, readable without this package: manifest, shards, splits, loading.

A dataset is a folder::

    manifest.json          # what was collected and how; splits; the shard list with checksums
    rooms/room-00000.npz   # one compressed shard per room

Each shard holds ``ranges_mm`` (uint16, ``(n, num_beams)``: ranges in millimetres, 0 = no valid
return, so 1 mm resolution), ``poses`` (float32 ``(n, 3)``: x, y, yaw in the room's world frame),
``trajectory`` and ``step`` (int32 ``(n,)``), ``room_seed`` (int64 scalar; rebuilds the room with
``env.reset(options={"room_seed": ...})``) and ``target_relative`` (float32 ``(n, 2)``: the target
pole's centre in the robot frame, for probes). Shards are written atomically and checked against
the manifest's sha256 on load, so an interrupted collection resumes at the first missing room
and a damaged shard is reported by name.

A folder imported from a real recording
(:func:`~lidar_nav_envs.datasets.recordings.import_recording`) stores blocks of its trajectory
as the rooms, with poses as float64 (NaN without poses) and ``timestamps`` (float64 ``(n,)``,
seconds; NaN without them), and its manifest's ``"import"`` entry says what was read
(:class:`~lidar_nav_envs.datasets.recordings.ImportSummary`).

Splits are by room (train, validation and test rooms never share a room), drawn from the
collection seed, so the test split is the same for everyone who collects with that seed.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs.io import atomic_write

SPLITS = ("train", "validation", "test")
FORMAT_VERSION = 1
MM = 1000.0

MAX_STORED_RANGE = np.iinfo(np.uint16).max / MM
"""The longest range a dataset stores (metres): ``ranges_mm`` is uint16 millimetres."""


class DatasetError(ValueError):
    """A dataset folder or shard is missing, damaged or inconsistent (the message names it)."""


def shard_file(room: int) -> str:
    """A room's shard, relative to the dataset folder."""
    return f"rooms/room-{room:05d}.npz"


def shard_path(folder: Path, room: int) -> Path:
    """A room's shard in the dataset folder ``folder``."""
    return folder / shard_file(room)


def shard_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A shard's file content (a compressed ``.npz``; the same arrays give the same bytes)."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def write_shard(path: Path, arrays: dict[str, np.ndarray]) -> str:
    """Write a shard atomically; returns its sha256 (hex), as the manifest records it."""
    data = shard_bytes(arrays)
    with atomic_write(path) as handle:
        handle.write(data)
    return hashlib.sha256(data).hexdigest()


def file_sha256(path: Path) -> str:
    """The sha256 (hex) of a file's content."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_manifest(folder: str | os.PathLike) -> dict[str, Any]:
    """The manifest of a dataset folder (checked for the fields this package writes)."""
    path = Path(folder) / "manifest.json"
    if not path.exists():
        raise DatasetError(f"{path} not found: is {folder} a dataset folder (lidar-nav collect)?")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise DatasetError(f"{path} is not valid JSON: {error}") from error
    missing = {"format_version", "collection", "lidar", "splits", "shards"} - set(manifest)
    if missing:
        raise DatasetError(f"{path} lacks {sorted(missing)}: not a dataset manifest")
    if manifest["format_version"] != FORMAT_VERSION:
        raise DatasetError(
            f"{path} has format version {manifest['format_version']}, "
            f"this package reads {FORMAT_VERSION}"
        )
    return manifest


@dataclass(frozen=True, eq=False)
class ScanDataset:
    """Scans of one split, in memory.

    Attributes:
        ranges: float32 ``(n, num_beams)`` in metres, 0.0 = no valid return.
        poses: ``(n, 3)``, float32 (float64 in a folder imported from a recording);
            target_relative: float32 ``(n, 2)`` (robot frame).
        room: int ``(n,)`` room index; trajectory, step: int ``(n,)``.
        lidar: the sensor's configuration (a dict of :class:`~lidar_nav_envs.sensor.LidarConfig`
            fields); collection: the collection's configuration; split: its name.
    """

    ranges: np.ndarray
    poses: np.ndarray
    target_relative: np.ndarray
    room: np.ndarray
    trajectory: np.ndarray
    step: np.ndarray
    lidar: dict[str, Any] = field(default_factory=dict)
    collection: dict[str, Any] = field(default_factory=dict)
    split: str = "train"

    def __len__(self) -> int:
        return len(self.ranges)

    def lidar_config(self):
        from lidar_nav_envs.sensor import LidarConfig

        return LidarConfig(**self.lidar)


SHARD_ARRAYS = ("ranges_mm", "poses", "target_relative", "trajectory", "step", "room_seed")
IMPORTED_ARRAYS = ("timestamps",)
"""Shard arrays of a folder imported from a recording, beside :data:`SHARD_ARRAYS`."""


def read_shard(path: Path, sha256: str) -> dict[str, np.ndarray]:
    """A shard's arrays, checked against the manifest's ``sha256``; a missing, damaged or
    unreadable shard is a :class:`DatasetError` naming the file."""
    if not path.exists():
        raise DatasetError(f"{path} is missing; resume the collection to restore it")
    data = path.read_bytes()
    if hashlib.sha256(data).hexdigest() != sha256:
        raise DatasetError(
            f"{path} does not match its checksum in the manifest (damaged or "
            "truncated); delete it and resume the collection"
        )
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as shard:
            arrays = {name: shard[name] for name in SHARD_ARRAYS}
            arrays.update({name: shard[name] for name in IMPORTED_ARRAYS if name in shard})
    except (ValueError, KeyError, OSError) as error:
        raise DatasetError(f"{path} is not a readable shard: {error}") from error
    return arrays


def split_size(folder: str | os.PathLike, split: str = "train") -> int:
    """How many scans one split of a collected dataset holds (from its manifest alone)."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    manifest = read_manifest(folder)
    shards = manifest["shards"]
    return sum(
        int(shards[str(room)]["scans"])
        for room in manifest["splits"].get(split, [])
        if str(room) in shards
    )


def load_split(folder: str | os.PathLike, split: str = "train") -> ScanDataset:
    """Load one split of a collected dataset; fails clearly on missing or damaged shards."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    folder = Path(folder)
    manifest = read_manifest(folder)
    rooms: Sequence[int] = manifest["splits"].get(split, [])
    if not rooms:
        raise DatasetError(f"{folder} has no rooms in its {split!r} split")
    parts: dict[str, list[np.ndarray]] = {
        k: [] for k in ("ranges", "poses", "target", "room", "traj", "step")
    }
    for room in rooms:
        entry = manifest["shards"].get(str(room))
        if entry is None:
            raise DatasetError(
                f"{folder}: room {room} of the {split!r} split was not collected "
                "yet; resume the collection (lidar-nav collect ... same folder)"
            )
        shard = read_shard(folder / entry["file"], entry["sha256"])
        parts["ranges"].append(shard["ranges_mm"].astype(np.float32) / np.float32(MM))
        parts["poses"].append(shard["poses"])
        parts["target"].append(shard["target_relative"])
        parts["room"].append(np.full(len(shard["step"]), room, dtype=np.int64))
        parts["traj"].append(shard["trajectory"])
        parts["step"].append(shard["step"])
    return ScanDataset(
        ranges=np.concatenate(parts["ranges"]),
        poses=np.concatenate(parts["poses"]),
        target_relative=np.concatenate(parts["target"]),
        room=np.concatenate(parts["room"]),
        trajectory=np.concatenate(parts["traj"]),
        step=np.concatenate(parts["step"]),
        lidar=manifest["lidar"],
        collection=manifest["collection"],
        split=split,
    )
