"""Collecting a dataset in simulation: :class:`CollectionConfig`, the paper's presets,
:func:`collect` (resumable, in one process, a pool or on a Ray cluster).

Collection follows the paper ("VAE Datasets"): in each room the robot is placed at random poses
and drives randomly at 5 Hz in small steps until it collides or a step limit is reached. Every
step's scan is recorded with the env's own noise. The shards and the manifest are written in the
form of :mod:`lidar_nav_envs.datasets.folder`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs import seeds
from lidar_nav_envs._runtime import machine_record, machines_after
from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.cluster import JobOutput, run_jobs
from lidar_nav_envs.datasets.folder import (
    FORMAT_VERSION,
    MM,
    SPLITS,
    DatasetError,
    file_sha256,
    read_manifest,
    shard_bytes,
    shard_file,
    shard_path,
)
from lidar_nav_envs.io import write_json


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


@dataclass(frozen=True)
class RoomJob:
    """One room of a collection: a job of :func:`collect`'s executor."""

    config: CollectionConfig
    room: int

    @property
    def key(self) -> str:
        return f"room-{self.room:05d}"


def collect_shard(job: RoomJob) -> JobOutput:
    """Collect one room; its shard comes back as a file of the dataset folder (a job of
    :func:`lidar_nav_envs.cluster.run_jobs`, in any process or on any node)."""
    arrays = collect_room(job.config, job.room)
    data = shard_bytes(arrays)
    return JobOutput(
        key=job.key,
        summary={
            "room": job.room,
            "sha256": hashlib.sha256(data).hexdigest(),
            "scans": len(arrays["step"]),
        },
        files={shard_file(job.room): data},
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
    others are (re)collected, one job per room (:func:`collect_shard`), in ``workers``
    processes or as jobs on the Ray cluster at ``ray_address``
    (:func:`lidar_nav_envs.cluster.run_jobs`). Each shard comes back to this process, which
    writes it and the manifest as rooms finish, so the workers need no access to ``folder``.
    Re-running after an interruption thus finishes the job, and the result equals an
    uninterrupted run, in one process, a pool or on a cluster (collection is deterministic).
    ``progress(iterable, total)`` wraps the stream of finished rooms' outputs (e.g. a tqdm bar).
    """
    folder = Path(folder)
    manifest_path = folder / "manifest.json"
    shards: dict[str, dict[str, Any]] = {}
    earlier = None  # the machines of the earlier sessions
    if manifest_path.exists():
        existing = read_manifest(folder)
        earlier = existing.get("machines")
        if existing["collection"] != _as_json(asdict(config)):
            raise DatasetError(
                f"{manifest_path} was collected with another configuration; choose a new folder "
                f"or the same settings (recorded: {existing['collection']})"
            )
        shards = existing["shards"]
    todo = []
    for room in range(config.rooms):
        entry = shards.get(str(room))
        path = shard_path(folder, room)
        if entry is not None and path.exists() and file_sha256(path) == entry["sha256"]:
            continue
        shards.pop(str(room), None)
        todo.append(room)

    manifest = {
        "format_version": FORMAT_VERSION,
        "collection": asdict(config),
        "lidar": _lidar_config(config.env_id),
        "splits": config.room_splits(),
        "shards": shards,
        "machines": machines_after(earlier, machine_record()),
    }

    def save() -> None:
        manifest["complete"] = len(shards) == config.rooms
        manifest["num_scans"] = sum(entry["scans"] for entry in shards.values())
        write_json(manifest_path, manifest)

    save()
    jobs = [RoomJob(config, room) for room in todo]
    runner = run_jobs(collect_shard, jobs, workers=workers, ray_address=ray_address, out=folder)
    outputs: Iterable[JobOutput] = runner if progress is None else progress(runner, len(jobs))
    try:
        for count, output in enumerate(outputs, start=1):
            room = output.summary["room"]
            shards[str(room)] = {
                "file": shard_file(room),
                "sha256": output.summary["sha256"],
                "scans": output.summary["scans"],
            }
            if count % 10 == 0 or count == len(jobs):
                save()
    finally:
        save()
        runner.close()  # stops the executor where the loop ended early
    return manifest_path


def _as_json(value: Any) -> Any:
    """``value`` as it reads back from JSON (tuples become lists)."""
    return json.loads(json.dumps(value))
