"""Scan datasets for training encoders: collection by random driving, storage, splits.

Collection follows the paper ("VAE Datasets"): in each room the robot is placed at random poses
and drives randomly at 5 Hz in small steps until it collides or a step limit is reached. Every
step's scan is recorded with the env's own noise.

Storage (readable without this package)
---------------------------------------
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

A folder imported from a real recording (:func:`import_recording`) stores blocks of its
trajectory as the rooms, with poses as float64 (NaN without poses) and ``timestamps`` (float64
``(n,)``, seconds; NaN without them), and its manifest's ``"import"`` entry says what was read
(:class:`ImportSummary`).

Splits are by room (train, validation and test rooms never share a room), drawn from the
collection seed, so the test split is the same for everyone who collects with that seed.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lidar_nav_envs import seeds
from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.cluster import TaskOutput, run_tasks
from lidar_nav_envs.io import atomic_write, write_json

if TYPE_CHECKING:
    from lidar_nav_envs.readers import RecordedScans
    from lidar_nav_envs.readers.report import ReadReport

SPLITS = ("train", "validation", "test")
FORMAT_VERSION = 1
MM = 1000.0


class DatasetError(ValueError):
    """A dataset folder or shard is missing, damaged or inconsistent (the message names it)."""


@dataclass(frozen=True)
class CollectionConfig:
    """How a dataset is collected.

    Attributes:
        env_id: the registered env to drive in (its room generator, lidar and noise).
        rooms: number of rooms.
        trajectories_per_room: random-driving trajectories per room (each from a new pose).
        max_steps: scans per trajectory at most (a collision or reaching the pole ends it early).
        speed: driving speed in m/s; at 5 Hz each step moves ``speed / 5`` metres.
        turn_std_deg: standard deviation of the heading change per step (degrees).
        split_fractions: fractions of rooms for train, validation and test.
        seed: fixes rooms, poses, driving, noise and the split.
        backend: the lidar backend (``"analytic"`` is exact and fast; ``"pybullet"`` works too).
    """

    env_id: str = "SimpleRoom-v0"
    rooms: int = 250
    trajectories_per_room: int = 10
    max_steps: int = 50
    speed: float = 0.5
    turn_std_deg: float = 20.0
    split_fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)
    seed: int = 0
    backend: str = "analytic"

    def __post_init__(self) -> None:
        name = type(self).__name__
        check_integer(name, "rooms", self.rooms, low=1, high=10**7)
        check_integer(name, "trajectories_per_room", self.trajectories_per_room, low=1, high=10**6)
        check_integer(name, "max_steps", self.max_steps, low=1, high=10**6)
        check_number(name, "speed", self.speed, low=0.0, high=10.0, low_inclusive=False)
        check_number(name, "turn_std_deg", self.turn_std_deg, low=0.0, high=180.0)
        check_integer(name, "seed", self.seed, low=0, high=2**63 - 1)
        if not isinstance(self.split_fractions, (tuple, list)) or not all(
            isinstance(f, (int, float)) and not isinstance(f, bool) and math.isfinite(f)
            for f in self.split_fractions
        ):
            raise TypeError(
                f"{name}.split_fractions must be three numbers (train, validation, test), "
                f"got {self.split_fractions!r}"
            )
        fractions = tuple(self.split_fractions)
        if (
            len(fractions) != 3
            or any(f < 0 for f in fractions)
            or not math.isclose(sum(fractions), 1.0)
        ):
            raise ValueError(
                f"{name}.split_fractions must be three non-negative fractions summing to 1, "
                f"got {self.split_fractions!r}"
            )
        object.__setattr__(self, "split_fractions", fractions)

    def room_splits(self) -> dict[str, list[int]]:
        """Room indices per split: a seeded permutation cut by ``split_fractions``.

        A split with a non-zero fraction gets at least one room (where there are enough rooms),
        so small datasets still have validation and test rooms.
        """
        order = np.random.default_rng([self.seed, seeds.SPLIT_ROOMS]).permutation(self.rooms)
        _, val_fraction, test_fraction = self.split_fractions
        n_val = round(val_fraction * self.rooms)
        n_test = round(test_fraction * self.rooms)
        if self.rooms >= 3:
            n_val = max(n_val, 1 if val_fraction > 0 else 0)
            n_test = max(n_test, 1 if test_fraction > 0 else 0)
        n_train = self.rooms - n_val - n_test
        parts = (order[:n_train], order[n_train : n_train + n_val], order[n_train + n_val :])
        return {
            split: sorted(int(i) for i in part) for split, part in zip(SPLITS, parts, strict=True)
        }


PRESETS: dict[str, CollectionConfig] = {
    "simple": CollectionConfig(env_id="SimpleRoom-v0", rooms=250, trajectories_per_room=10),
    "cluttered": CollectionConfig(env_id="ClutteredRoom-v0", rooms=100, trajectories_per_room=250),
}
"""The paper's datasets: 250 simple rooms x 10 trajectories; 100 cluttered rooms x 250."""


def preset(name: str, **overrides: Any) -> CollectionConfig:
    """A preset with some fields replaced, e.g. ``preset("simple", rooms=20)``."""
    if name not in PRESETS:
        raise ValueError(f"unknown dataset preset {name!r}; presets: {sorted(PRESETS)}")
    return replace(PRESETS[name], **overrides)


def _room_rng_seed(config: CollectionConfig, room: int) -> list[int]:
    return [config.seed, seeds.COLLECTION_ROOMS, room]


def collect_room(config: CollectionConfig, room: int) -> dict[str, np.ndarray]:
    """Drive every trajectory of one room; returns the shard's arrays."""
    import gymnasium as gym

    import lidar_nav_envs  # noqa: F401  (registers the ids)

    rng = np.random.default_rng(_room_rng_seed(config, room))
    env = gym.make(
        config.env_id,
        backend=config.backend,
        goal_in_observation=False,
        task={"max_targets": config.max_steps},
    ).unwrapped
    room_seed = _usable_room_seed(env, rng)
    step_length = config.speed / 5.0
    turn_std = math.radians(config.turn_std_deg)
    ranges, poses, targets, trajectory, step = [], [], [], [], []
    try:
        for t in range(config.trajectories_per_room):
            scan, info = env.reset(
                seed=int(rng.integers(0, 2**31 - 1)), options={"room_seed": room_seed}
            )
            for k in range(config.max_steps):
                ranges.append(scan)
                poses.append(info["robot_pose"])
                targets.append(info["target_relative"])
                trajectory.append(t)
                step.append(k)
                if k == config.max_steps - 1:
                    break
                turn = rng.normal(0.0, turn_std)
                action = np.array(
                    [step_length * math.cos(turn), step_length * math.sin(turn)], dtype=np.float32
                )
                scan, _, terminated, truncated, info = env.step(action)
                if terminated or truncated:
                    break
    finally:
        env.close()
    return {
        "ranges_mm": np.round(np.stack(ranges) * MM).astype(np.uint16),
        "poses": np.stack(poses).astype(np.float32),
        "target_relative": np.stack(targets).astype(np.float32),
        "trajectory": np.array(trajectory, dtype=np.int32),
        "step": np.array(step, dtype=np.int32),
        "room_seed": np.array(room_seed, dtype=np.int64),
    }


ROOM_ATTEMPTS = 20
"""Rooms drawn for one room index before collection gives up (a room is unusable when no start
pose can reach its target)."""


def _usable_room_seed(env, rng: np.random.Generator) -> int:
    from lidar_nav_envs.worlds import WorldGenerationError

    for _ in range(ROOM_ATTEMPTS):
        room_seed = int(rng.integers(0, 2**63 - 1))
        try:
            env.reset(seed=0, options={"room_seed": room_seed})
        except WorldGenerationError:
            continue
        return room_seed
    raise WorldGenerationError(f"no usable room in {ROOM_ATTEMPTS} attempts")


def _shard_file(room: int) -> str:
    """A room's shard, relative to the dataset folder."""
    return f"rooms/room-{room:05d}.npz"


def _shard_path(folder: Path, room: int) -> Path:
    return folder / _shard_file(room)


def _shard_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A shard's file content (a compressed ``.npz``; the same arrays give the same bytes)."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def _write_shard(path: Path, arrays: dict[str, np.ndarray]) -> str:
    data = _shard_bytes(arrays)
    with atomic_write(path) as handle:
        handle.write(data)
    return hashlib.sha256(data).hexdigest()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class RoomTask:
    """One room of a collection: a task of :func:`collect`'s executor."""

    config: CollectionConfig
    room: int

    @property
    def key(self) -> str:
        return f"room-{self.room:05d}"


def collect_shard(task: RoomTask) -> TaskOutput:
    """Collect one room; its shard comes back as a file of the dataset folder (a task of
    :func:`lidar_nav_envs.cluster.run_tasks`, in any process or on any node)."""
    arrays = collect_room(task.config, task.room)
    data = _shard_bytes(arrays)
    return TaskOutput(
        key=task.key,
        summary={
            "room": task.room,
            "sha256": hashlib.sha256(data).hexdigest(),
            "scans": len(arrays["step"]),
        },
        files={_shard_file(task.room): data},
    )


def _lidar_config(env_id: str) -> dict[str, Any]:
    import gymnasium as gym

    import lidar_nav_envs  # noqa: F401

    env = gym.make(env_id, backend="analytic").unwrapped
    lidar = asdict(env.lidar)
    env.close()
    return lidar


def collect(
    config: CollectionConfig,
    folder: str | os.PathLike,
    *,
    workers: int = 1,
    ray_address: str | None = None,
    progress: Callable[[Iterable[Any], int], Iterable[Any]] | None = None,
) -> Path:
    """Collect (or resume collecting) a dataset into ``folder``; returns the manifest path.

    Rooms whose shard already exists with the checksum recorded in the manifest are kept; the
    others are (re)collected, one task per room (:func:`collect_shard`), in ``workers``
    processes or as tasks on the Ray cluster at ``ray_address``
    (:func:`lidar_nav_envs.cluster.run_tasks`). Each shard comes back to this process, which
    writes it and the manifest as rooms finish, so the workers need no access to ``folder``.
    Re-running after an interruption thus finishes the job, and the result equals an
    uninterrupted run, in one process, a pool or on a cluster (collection is deterministic).
    ``progress(iterable, total)`` wraps the stream of finished rooms' outputs (e.g. a tqdm bar).
    """
    folder = Path(folder)
    manifest_path = folder / "manifest.json"
    shards: dict[str, dict[str, Any]] = {}
    if manifest_path.exists():
        existing = read_manifest(folder)
        if existing["collection"] != _as_json(asdict(config)):
            raise DatasetError(
                f"{manifest_path} was collected with another configuration; choose a new folder "
                f"or the same settings (recorded: {existing['collection']})"
            )
        shards = existing["shards"]
    todo = []
    for room in range(config.rooms):
        entry = shards.get(str(room))
        path = _shard_path(folder, room)
        if entry is not None and path.exists() and _sha256(path) == entry["sha256"]:
            continue
        shards.pop(str(room), None)
        todo.append(room)

    manifest = {
        "format_version": FORMAT_VERSION,
        "collection": asdict(config),
        "lidar": _lidar_config(config.env_id),
        "splits": config.room_splits(),
        "shards": shards,
    }

    def save() -> None:
        manifest["complete"] = len(shards) == config.rooms
        manifest["num_scans"] = sum(entry["scans"] for entry in shards.values())
        write_json(manifest_path, manifest)

    save()
    tasks = [RoomTask(config, room) for room in todo]
    runner = run_tasks(collect_shard, tasks, workers=workers, ray_address=ray_address, out=folder)
    outputs: Iterable[TaskOutput] = runner if progress is None else progress(runner, len(tasks))
    try:
        for count, output in enumerate(outputs, start=1):
            room = output.summary["room"]
            shards[str(room)] = {
                "file": _shard_file(room),
                "sha256": output.summary["sha256"],
                "scans": output.summary["scans"],
            }
            if count % 10 == 0 or count == len(tasks):
                save()
    finally:
        save()
        runner.close()  # stops the executor where the loop ended early
    return manifest_path


def _as_json(value: Any) -> Any:
    """``value`` as it reads back from JSON (tuples become lists)."""
    return json.loads(json.dumps(value))


def read_manifest(folder: str | os.PathLike) -> dict[str, Any]:
    """The manifest of a dataset folder (checked for the fields this module writes)."""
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


def _read_shard(path: Path, sha256: str) -> dict[str, np.ndarray]:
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
        shard = _read_shard(folder / entry["file"], entry["sha256"])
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


MAX_STORED_RANGE = np.iinfo(np.uint16).max / MM
"""The longest range a dataset stores (metres): ``ranges_mm`` is uint16 millimetres."""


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
        digest = _write_shard(_shard_path(folder, block), arrays)
        shards[str(block)] = {"file": f"rooms/room-{block:05d}.npz", "sha256": digest, "scans": n}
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
        _read_shard(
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
