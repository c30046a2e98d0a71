"""Scan datasets for training encoders: collection by random driving, storage, splits, and
real recordings imported in the same form.

The modules:

- :mod:`~lidar_nav_envs.datasets.folder`: the dataset folder, readable without this package
  (manifest, shards with checksums, splits by room), :func:`read_manifest`, :func:`load_split`
  and :class:`ScanDataset`, :class:`DatasetError`;
- :mod:`~lidar_nav_envs.datasets.collection`: :class:`CollectionConfig`, the paper's
  :data:`PRESETS`, :func:`collect` (resumable; in one process, a pool or on a Ray cluster);
- :mod:`~lidar_nav_envs.datasets.recordings`: :func:`import_recording` (a real recording as a
  dataset folder), :func:`describe_import` (its :class:`ImportSummary` in words),
  :func:`load_recording` (the recording read back).

Every name below is importable from ``lidar_nav_envs.datasets``.
"""

from __future__ import annotations

from lidar_nav_envs.datasets.collection import (
    PRESETS,
    ROOM_ATTEMPTS,
    CollectionConfig,
    RoomJob,
    collect,
    collect_room,
    collect_shard,
    preset,
)
from lidar_nav_envs.datasets.folder import (
    FORMAT_VERSION,
    IMPORTED_ARRAYS,
    MAX_STORED_RANGE,
    MM,
    SHARD_ARRAYS,
    SPLITS,
    DatasetError,
    ScanDataset,
    load_split,
    read_manifest,
    split_size,
)
from lidar_nav_envs.datasets.recordings import (
    ImportSummary,
    describe_import,
    import_recording,
    load_recording,
)

__all__ = [
    "FORMAT_VERSION",
    "IMPORTED_ARRAYS",
    "MAX_STORED_RANGE",
    "MM",
    "PRESETS",
    "ROOM_ATTEMPTS",
    "SHARD_ARRAYS",
    "SPLITS",
    "CollectionConfig",
    "DatasetError",
    "ImportSummary",
    "RoomJob",
    "ScanDataset",
    "collect",
    "collect_room",
    "collect_shard",
    "describe_import",
    "import_recording",
    "load_recording",
    "load_split",
    "preset",
    "read_manifest",
    "split_size",
]
