"""Importing a real recording as a dataset folder, and reading it back:
:func:`import_recording`, :func:`describe_import` (the :class:`ImportSummary` in words),
:func:`load_recording`.

An imported folder has the form of :mod:`lidar_nav_envs.datasets.folder`: blocks of the
recording's trajectory are its rooms, and its manifest's ``"import"`` entry says what was read.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.datasets.collection import CollectionConfig
from lidar_nav_envs.datasets.folder import (
    FORMAT_VERSION,
    MAX_STORED_RANGE,
    MM,
    SPLITS,
    DatasetError,
    read_manifest,
    read_shard,
    shard_file,
    shard_path,
    write_shard,
)
from lidar_nav_envs.io import write_json

if TYPE_CHECKING:
    from lidar_nav_envs.readers import RecordedScans
    from lidar_nav_envs.readers.report import ReadReport


@dataclass(frozen=True)
class ImportSummary:
    """What an import read: the ``"import"`` entry of an imported folder's manifest, and the
    summary ``lidar-nav import-scans`` prints (:func:`describe_import`).

    Attributes:
        source: the recording's name (its file).
        scans: the scans read, all of them stored.
        angles: the beam angles as read (radians, sensor frame).
        read_max_range: the recording's maximum range as read (metres).
        max_range: the import's ``max_range`` (metres): ranges at or beyond it are stored as no
            return, where it is shorter than ``read_max_range``.
        cut: the valid ranges read that this made no return.
        report: what the reader passed over: the lines not read as scans, by kind, and the raw
            values read as no return, by reason
            (:class:`~lidar_nav_envs.readers.report.ReadReport`).
        poses: the pose check in words (:mod:`lidar_nav_envs.readers.poses`): ``"consistent:
            ..."``, ``"like raw odometry: ..."``, ``"no revisits, not checked (...)"``, or
            ``"none in the recording"``.
    """

    source: str
    scans: int
    angles: tuple[float, ...]
    read_max_range: float
    max_range: float
    cut: int
    report: ReadReport
    poses: str

    def lines(self) -> list[str]:
        """What was read, in words: one line per subject."""
        source = self.source or "the recording"
        return [
            f"read {self.scans} scans of {len(self.angles)} beams from {source} "
            f"(maximum range {self.read_max_range:g} m)",
            *self.report.lines(),
            f"poses: {self.poses}",
        ]

    def as_json(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "scans": self.scans,
            "angles": list(self.angles),
            "read_max_range": self.read_max_range,
            "max_range": self.max_range,
            "cut": self.cut,
            "report": self.report.as_json(),
            "poses": self.poses,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ImportSummary:
        from lidar_nav_envs.readers.report import ReadReport

        return cls(
            source=str(data["source"]),
            scans=int(data["scans"]),
            angles=tuple(float(angle) for angle in data["angles"]),
            read_max_range=float(data["read_max_range"]),
            max_range=float(data["max_range"]),
            cut=int(data["cut"]),
            report=ReadReport.from_json(data["report"]),
            poses=str(data["poses"]),
        )


def import_recording(
    recording: RecordedScans,
    folder: str | os.PathLike,
    *,
    block_scans: int = 100,
    split_fractions: tuple[float, float, float] = (0.8, 0.1, 0.1),
    seed: int = 0,
    max_range: float = 10.0,
) -> Path:
    """Store a recording (:class:`~lidar_nav_envs.readers.RecordedScans`) as a dataset folder.

    The trajectory is cut into contiguous blocks of ``block_scans`` scans; each block is a shard
    (a "room" of the split), and blocks are assigned to train, validation and test by a seeded
    permutation, so test scans are not the neighbours of training scans (except at block
    boundaries). Ranges at or beyond ``max_range`` (metres) become no return; poses (float64)
    and timestamps are stored, the target positions (there is no pole in a recording) are
    NaN. The manifest's ``"import"`` entry (:class:`ImportSummary`) keeps the beam angles,
    what the reader passed over and the pose check's result; :func:`describe_import` puts it
    in words, and :func:`load_recording` gives the recording back. Returns the manifest path.

    Refused with a :class:`DatasetError`, before anything is written: a recording too short to
    give every split with a non-zero fraction at least one block (the message names the block
    counts per split), and valid ranges longer than :data:`MAX_STORED_RANGE` (65.535 m, the
    uint16 millimetres of ``ranges_mm``): import those with a ``max_range`` of at most that.
    Poses that look like raw odometry, or that cannot be checked (no revisits; see
    :func:`~lidar_nav_envs.readers.check_poses`), are stored with a
    :class:`~lidar_nav_envs.readers.PoseWarning`.
    """
    from lidar_nav_envs.readers import check_poses

    check_integer("import_recording", "block_scans", block_scans, low=1, high=10**7)
    check_number("import_recording", "max_range", max_range, low=0.0, low_inclusive=False)
    read_max_range = recording.max_range
    cut = int(np.count_nonzero(recording.ranges >= max_range))
    if max_range < recording.max_range:
        recording = recording.with_max_range(max_range)
    count = len(recording)
    blocks = math.ceil(count / block_scans)
    splits = CollectionConfig(
        rooms=blocks, split_fractions=split_fractions, seed=seed
    ).room_splits()
    _check_import_splits(recording.source, count, block_scans, split_fractions, splits)
    ranges_mm = _stored_millimetres(recording.ranges, recording.source)
    poses_checked = "none in the recording"
    if recording.poses is not None:
        consistency = check_poses(recording, action="warn", what="replaying or mapping the dataset")
        poses_checked = consistency.describe()
        if consistency.checked:
            poses_checked = f"{consistency.verdict}: {poses_checked}"
    summary = ImportSummary(
        source=recording.source,
        scans=count,
        angles=tuple(float(angle) for angle in recording.angles),
        read_max_range=read_max_range,
        max_range=max_range,
        cut=cut,
        report=recording.report,
        poses=poses_checked,
    )
    poses = np.full((count, 3), np.nan) if recording.poses is None else recording.poses
    timestamps = np.full(count, np.nan) if recording.timestamps is None else recording.timestamps
    folder = Path(folder)
    shards = {}
    for block in range(blocks):
        part = slice(block * block_scans, min(count, (block + 1) * block_scans))
        n = part.stop - part.start
        arrays = {
            "ranges_mm": ranges_mm[part],
            "poses": poses[part].astype(np.float64),
            "timestamps": timestamps[part].astype(np.float64),
            "target_relative": np.full((n, 2), np.nan, dtype=np.float32),
            "trajectory": np.zeros(n, dtype=np.int32),
            "step": np.arange(part.start, part.stop, dtype=np.int32),
            "room_seed": np.array(-1, dtype=np.int64),
        }
        digest = write_shard(shard_path(folder, block), arrays)
        shards[str(block)] = {"file": shard_file(block), "sha256": digest, "scans": n}
    lidar = recording.lidar_config()
    manifest = {
        "format_version": FORMAT_VERSION,
        "collection": {
            "env_id": "RealScanReplay-v0",
            "source": recording.source,
            "rooms": blocks,
            "block_scans": block_scans,
            "seed": seed,
            "split_fractions": list(split_fractions),
            "max_range": max_range,
            "trajectories_per_room": 1,
            "max_steps": block_scans,
        },
        "lidar": asdict(lidar),
        "splits": splits,
        "shards": shards,
        "complete": True,
        "num_scans": count,
        "import": summary.as_json(),
    }
    return write_json(folder / "manifest.json", manifest)


def describe_import(folder: str | os.PathLike) -> str:
    """The summary of an imported folder, in lines: what was read (scans, lines not read as
    scans by kind, no-return values by reason, the pose check) and how it is stored."""
    manifest = read_manifest(folder)
    collection = manifest["collection"]
    splits = ", ".join(f"{split} {len(manifest['splits'].get(split, []))}" for split in SPLITS)
    lines = []
    cut = "ranges stored as read"
    if "import" in manifest:
        summary = ImportSummary.from_json(manifest["import"])
        lines = summary.lines()
        if summary.max_range < summary.read_max_range:
            cut = (
                f"ranges from {summary.max_range:g} m up stored as no return "
                f"({summary.cut} reading(s))"
            )
    lines.append(
        f"stored {manifest['num_scans']} scans of {collection['source']} in {folder}: "
        f"{collection['rooms']} blocks of {collection['block_scans']} scans (splits: {splits}), "
        f"{cut}"
    )
    return "\n".join(lines)


def _check_import_splits(
    source: str,
    count: int,
    block_scans: int,
    split_fractions: Sequence[float],
    splits: dict[str, list[int]],
) -> None:
    empty = [
        split
        for split, fraction in zip(SPLITS, split_fractions, strict=True)
        if fraction > 0 and not splits[split]
    ]
    if empty:
        sizes = ", ".join(f"{split} {len(splits[split])}" for split in SPLITS)
        blocks = sum(len(rooms) for rooms in splits.values())
        raise DatasetError(
            f"{source or 'the recording'}: {count} scans make {blocks} "
            f"block(s) of {block_scans} scans, split as {sizes} block(s): the "
            f"{' and '.join(empty)} split(s) would be empty; every split needs a block, so use "
            f"at least 3 blocks (block_scans <= {max(count // 3, 1)}) or a longer recording"
        )


def _stored_millimetres(ranges: np.ndarray, source: str) -> np.ndarray:
    """Ranges (metres) as the uint16 millimetres of ``ranges_mm``; refuses what cannot fit."""
    millimetres = np.round(ranges * MM)  # float32 arithmetic, as the datasets were written
    too_long = millimetres > np.iinfo(np.uint16).max
    if too_long.any():
        longest = np.format_float_positional(ranges.max(), trim="-")  # all its digits
        raise DatasetError(
            f"{source or 'the recording'}: {int(too_long.sum())} valid range(s) above "
            f"{MAX_STORED_RANGE:g} m (the longest {longest} m) do not fit a dataset's ranges_mm "
            f"(uint16 millimetres, at most {np.iinfo(np.uint16).max} mm); import with "
            f"max_range <= {MAX_STORED_RANGE:g} (lidar-nav import-scans --max-range)"
        )
    return millimetres.astype(np.uint16)


def load_recording(folder: str | os.PathLike) -> RecordedScans:
    """The whole recording stored in a dataset folder made by :func:`import_recording`.

    Returns a :class:`~lidar_nav_envs.readers.RecordedScans` with every block in recording
    order (all splits): ranges in metres (millimetre resolution), the beam angles, poses
    (float64) and timestamps as read (``None`` where the recording had none; a folder
    imported before they were kept has the manifest lidar's beam angles and no timestamps),
    and the reader's report. A folder collected in simulation (its rooms are not one
    trajectory) is a :class:`DatasetError`.
    """
    from lidar_nav_envs.readers import RecordedScans
    from lidar_nav_envs.readers.report import ReadReport
    from lidar_nav_envs.sensor import LidarConfig

    folder = Path(folder)
    manifest = read_manifest(folder)
    collection = manifest["collection"]
    if collection.get("env_id") != "RealScanReplay-v0" or "block_scans" not in collection:
        raise DatasetError(
            f"{folder} was collected in {collection.get('env_id')!r}, not imported from a "
            "recording (lidar-nav import-scans): its rooms are not one trajectory"
        )
    blocks = int(collection["rooms"])
    missing = [block for block in range(blocks) if str(block) not in manifest["shards"]]
    if missing:
        raise DatasetError(f"{folder}: the blocks {missing} of the recording are missing")
    shards = [
        read_shard(
            folder / manifest["shards"][str(block)]["file"],
            manifest["shards"][str(block)]["sha256"],
        )
        for block in range(blocks)
    ]
    ranges = np.concatenate([shard["ranges_mm"] for shard in shards]).astype(np.float32)
    ranges /= np.float32(MM)
    poses = np.concatenate([shard["poses"] for shard in shards]).astype(np.float64)
    timestamps = None
    if all("timestamps" in shard for shard in shards):
        timestamps = np.concatenate([shard["timestamps"] for shard in shards])
    lidar = LidarConfig(**manifest["lidar"])
    summary = ImportSummary.from_json(manifest["import"]) if "import" in manifest else None
    return RecordedScans(
        ranges=ranges,
        angles=lidar.beam_angles if summary is None else np.array(summary.angles),
        max_range=max(lidar.max_range, float(ranges.max(initial=0.0))),
        poses=None if np.isnan(poses).any() else poses,
        timestamps=None if timestamps is None or np.isnan(timestamps).any() else timestamps,
        source=str(collection.get("source", folder.name)),
        report=ReadReport() if summary is None else summary.report,
    )
