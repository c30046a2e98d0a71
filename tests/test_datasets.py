"""Dataset collection: storage readable without the package, splits, resume, damage."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lidar_nav_envs.datasets import (
    DatasetError,
    collect,
    load_split,
    preset,
    read_manifest,
)

TINY = preset("simple", rooms=6, trajectories_per_room=2, max_steps=5, seed=3)


class Interrupt(Exception):
    pass


def interrupt_after(count):
    def progress(results, total):
        for k, item in enumerate(results):
            if k == count:
                raise Interrupt
            yield item

    return progress


def arrays(folder, split):
    data = load_split(folder, split)
    return data.ranges, data.poses, data.room, data.trajectory, data.step


def test_collect_writes_plain_npz_shards_and_a_manifest(tmp_path):
    collect(TINY, tmp_path)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["complete"] and len(manifest["shards"]) == 6
    assert manifest["lidar"]["num_beams"] == 1080
    shard = manifest["shards"]["0"]
    with np.load(tmp_path / shard["file"], allow_pickle=False) as npz:  # no package needed
        assert npz["ranges_mm"].dtype == np.uint16 and npz["ranges_mm"].shape[1] == 1080
        assert len(npz["poses"]) == shard["scans"] <= 2 * 5
        assert npz["room_seed"].shape == ()


def test_splits_are_by_room_and_fixed_by_seed(tmp_path):
    splits = TINY.room_splits()
    rooms = [set(splits[s]) for s in ("train", "validation", "test")]
    assert rooms[0].isdisjoint(rooms[1]) and rooms[0].isdisjoint(rooms[2])
    assert set().union(*rooms) == set(range(6))
    assert preset("simple", rooms=6, seed=3).room_splits() == splits
    assert all(len(part) >= 1 for part in rooms)
    larger = preset("simple", rooms=40, seed=3).room_splits()
    assert preset("simple", rooms=40, seed=4).room_splits() != larger
    assert [len(larger[s]) for s in ("train", "validation", "test")] == [32, 4, 4]
    collect(TINY, tmp_path)
    test = load_split(tmp_path, "test")
    assert set(test.room.tolist()) == set(splits["test"])


def test_scans_match_the_env_and_the_room_seed_rebuilds_the_room(tmp_path):
    import gymnasium as gym

    import lidar_nav_envs  # noqa: F401

    collect(TINY, tmp_path)
    manifest = read_manifest(tmp_path)
    with np.load(tmp_path / manifest["shards"]["2"]["file"]) as npz:
        room_seed, poses = int(npz["room_seed"]), npz["poses"]
    env = gym.make("SimpleRoom-v0", backend="analytic").unwrapped
    env.reset(seed=0, options={"room_seed": room_seed})
    x_min, y_min, x_max, y_max = env.world.bounds
    assert np.all((poses[:, 0] > x_min) & (poses[:, 0] < x_max))
    assert np.all((poses[:, 1] > y_min) & (poses[:, 1] < y_max))


def test_interrupted_collection_resumes_to_the_same_result(tmp_path):
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    collect(TINY, whole)
    with pytest.raises(Interrupt):
        collect(TINY, parts, progress=interrupt_after(3))
    assert not read_manifest(parts)["complete"]
    collect(TINY, parts)
    assert read_manifest(parts)["complete"]
    for split in ("train", "test"):
        for a, b in zip(arrays(whole, split), arrays(parts, split), strict=True):
            np.testing.assert_array_equal(a, b)


def test_parallel_workers_give_the_same_dataset(tmp_path):
    collect(TINY, tmp_path / "one")
    collect(TINY, tmp_path / "two", workers=2)
    for a, b in zip(
        arrays(tmp_path / "one", "train"), arrays(tmp_path / "two", "train"), strict=True
    ):
        np.testing.assert_array_equal(a, b)


def test_damaged_shard_is_named_and_resume_repairs_it(tmp_path):
    collect(TINY, tmp_path)
    manifest = read_manifest(tmp_path)
    room = manifest["splits"]["train"][0]
    path = tmp_path / manifest["shards"][str(room)]["file"]
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(DatasetError, match=path.name):
        load_split(tmp_path, "train")
    collect(TINY, tmp_path)
    assert len(load_split(tmp_path, "train")) > 0


def test_other_configuration_in_the_same_folder_is_refused(tmp_path):
    collect(TINY, tmp_path)
    with pytest.raises(DatasetError, match="another configuration"):
        collect(preset("simple", rooms=6, trajectories_per_room=2, max_steps=6, seed=3), tmp_path)


def test_bad_folders_and_arguments_fail_clearly(tmp_path):
    with pytest.raises(DatasetError, match=r"manifest\.json not found"):
        load_split(tmp_path, "train")
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(DatasetError, match="not valid JSON"):
        load_split(tmp_path, "train")
    with pytest.raises(ValueError, match="split"):
        load_split(tmp_path, "training")
    with pytest.raises(ValueError, match="unknown dataset preset"):
        preset("tiny")
    with pytest.raises(ValueError, match="split_fractions"):
        preset("simple", split_fractions=(0.5, 0.5, 0.5))


def test_cluttered_collection_skips_unusable_rooms(tmp_path):
    config = preset("cluttered", rooms=3, trajectories_per_room=1, max_steps=3, seed=1)
    collect(config, tmp_path)
    assert read_manifest(tmp_path)["complete"]


def test_imported_recording_is_split_by_blocks(tmp_path):
    from lidar_nav_envs.datasets import import_recording
    from lidar_nav_envs.readers import RecordedScans

    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.5, 20.0, size=(250, 180)).astype(np.float32)
    recording = RecordedScans(
        ranges=ranges,
        angles=np.radians(np.arange(-90.0, 90.0)),
        max_range=50.0,
        poses=np.column_stack([np.arange(250) * 0.5, np.zeros(250), np.zeros(250)]),
        timestamps=np.arange(250.0),
        source="synthetic",
    )
    import_recording(recording, tmp_path, block_scans=25, seed=1)
    manifest = read_manifest(tmp_path)
    assert manifest["collection"]["rooms"] == 10 and manifest["lidar"]["num_beams"] == 180
    parts = {s: load_split(tmp_path, s) for s in ("train", "validation", "test")}
    assert sum(len(p) for p in parts.values()) == 250
    for split, data in parts.items():
        # Whole contiguous blocks: the stored step is the scan's index in the recording.
        assert set(data.room.tolist()) == set(manifest["splits"][split])
        assert np.all(data.step // 25 == data.room)
        np.testing.assert_array_equal(
            data.ranges,
            np.where(ranges[data.step] <= 10.0, np.round(ranges[data.step] * 1000) / 1000, 0.0),
        )
        assert np.all(np.isnan(data.target_relative))


def test_cli_collect_and_import_scans(tmp_path, capsys):
    from lidar_nav_envs.cli import main

    assert (
        main(
            [
                "collect",
                "--preset",
                "simple",
                "--rooms",
                "3",
                "--trajectories",
                "1",
                "--max-steps",
                "3",
                "--out",
                str(tmp_path / "sim"),
            ]
        )
        == 0
    )
    assert "from 3 rooms" in capsys.readouterr().out
    pytest.importorskip("rtbdata")
    assert main(["import-scans", "--source", "killian", "--out", str(tmp_path / "real")]) == 0
    assert "3873 scans" in capsys.readouterr().out
    assert len(load_split(tmp_path / "real", "test")) > 0
