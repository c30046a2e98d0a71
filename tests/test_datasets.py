"""Dataset collection: storage readable without the package, splits, resume, damage."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from lidar_nav_envs.datasets import (
    MAX_STORED_RANGE,
    SPLITS,
    DatasetError,
    collect,
    import_recording,
    load_recording,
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
    assert read_manifest(tmp_path / "one") == read_manifest(tmp_path / "two")  # same shard bytes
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
    from lidar_nav_envs.readers import PoseWarning, RecordedScans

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
    with pytest.warns(PoseWarning, match="could not be checked"):  # a straight line
        import_recording(recording, tmp_path, block_scans=25, seed=1)
    whole = load_recording(tmp_path)  # the recording back, in order, from all splits
    np.testing.assert_array_equal(whole.ranges, np.where(ranges <= 10.0, np.round(ranges, 3), 0))
    np.testing.assert_allclose(whole.angles, recording.angles, rtol=0, atol=1e-12)
    np.testing.assert_allclose(whole.poses, recording.poses, rtol=0, atol=1e-5)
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


def straight_recording(ranges, source="synthetic"):
    from lidar_nav_envs.readers import RecordedScans

    ranges = np.asarray(ranges, dtype=np.float32)
    n = len(ranges)
    return RecordedScans(
        ranges=ranges,
        angles=np.radians(np.linspace(-90.0, 90.0, ranges.shape[1])),
        max_range=100.0,
        poses=np.column_stack([np.arange(n) * 0.5, np.zeros(n), np.zeros(n)]),
        source=source,
    )


@pytest.mark.filterwarnings("ignore::lidar_nav_envs.readers.PoseWarning")
def test_ranges_above_the_storable_maximum_are_refused_and_the_longest_stored_exactly(tmp_path):
    assert MAX_STORED_RANGE == 65.535
    ranges = np.full((30, 4), 5.0)
    ranges[7, 2] = 65.535  # exactly storable
    import_recording(straight_recording(ranges), tmp_path / "ok", block_scans=10, max_range=100)
    stored = load_recording(tmp_path / "ok").ranges
    assert stored[7, 2] == np.float32(65.535) and np.all(np.delete(stored.ravel(), 30) == 5.0)
    ranges[3, 1] = 81.83  # overflowed uint16 millimetres to 16.3 m before
    with pytest.raises(DatasetError, match=r"1 valid range\(s\) above 65.535 m.*max_range <="):
        import_recording(straight_recording(ranges), tmp_path / "no", block_scans=10, max_range=100)
    assert not (tmp_path / "no").exists()  # refused before anything is written
    import_recording(straight_recording(ranges), tmp_path / "cut", block_scans=10, max_range=60)
    assert load_recording(tmp_path / "cut").ranges[3, 1] == 0.0


@pytest.mark.filterwarnings("ignore::lidar_nav_envs.readers.PoseWarning")
def test_a_recording_too_short_for_the_splits_fails_at_import_naming_the_sizes(tmp_path):
    short = straight_recording(np.full((123, 4), 2.0), source="short.log")
    with pytest.raises(
        DatasetError,
        match=r"short\.log: 123 scans make 2 block\(s\) of 100 scans, split as train 2, "
        r"validation 0, test 0 block\(s\).*block_scans <= 41",
    ):
        import_recording(short, tmp_path / "short")
    assert not (tmp_path / "short").exists()
    import_recording(short, tmp_path / "short", block_scans=41)
    assert all(len(load_split(tmp_path / "short", split)) for split in SPLITS)


def test_load_recording_refuses_a_simulated_dataset(tmp_path):
    collect(TINY, tmp_path)
    with pytest.raises(DatasetError, match="not imported from a recording"):
        load_recording(tmp_path)


CLI_LOG = "".join(f"FLASER 4 1 2 3 4 {i * 0.5} 0 0 0 0 0 {i} host {i}\n" for i in range(40))


def test_cli_import_options_reach_the_reader(tmp_path, monkeypatch, capsys):
    import lidar_nav_envs.readers as readers
    from lidar_nav_envs.cli import main

    seen = {}
    real_read_scans = readers.read_scans

    def spy(path, **options):
        seen.update(options)
        return real_read_scans(path, on_error=options["on_error"])

    monkeypatch.setattr(readers, "read_scans", spy)
    log = tmp_path / "run.log"
    log.write_text(CLI_LOG)
    argv = ["import-scans", "--source", str(log), "--out", str(tmp_path / "a"), "--block-scans"]
    assert main([*argv, "10", "--topic", "/base_scan", "--on-error", "skip"]) == 0
    assert seen == {"topic": "/base_scan", "on_error": "skip"}
    seen.clear()
    options = ["--message", "FLASER", "--sensor-max-range", "3.5", "--max-range", "20"]
    assert main([*argv, "10", *options]) == 0
    assert seen == {"messages": ["FLASER"], "max_range": 3.5, "on_error": "raise"}
    assert "40 scans of run.log" in capsys.readouterr().out


def test_cli_import_errors_are_one_line_naming_file_and_line_exit_2(tmp_path, capsys):
    from lidar_nav_envs.cli import main

    lines = CLI_LOG.splitlines()
    lines.insert(6, "FLASER 4 1 x 3 4 0 0 0 0 0 0 1.0 h 1.0")  # line 7
    log = tmp_path / "bad.log"
    log.write_text("\n".join(lines) + "\n")
    argv = ["import-scans", "--source", str(log), "--block-scans", "10", "--out"]
    assert main([*argv, str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert (
        err.startswith("lidar-nav import-scans: error: ") and "bad.log: line 7: range: 'x'" in err
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main([*argv, str(tmp_path / "b"), "--on-error", "skip"]) == 0
    assert not [w for w in caught if "lidar_nav_envs" in w.filename or "skipped" in str(w)]
    out, err = capsys.readouterr()
    assert err == "" and "40 scans" in out  # the summary says what was skipped, and why
    assert "malformed FLASER lines: 1 (the first: line 7: range: 'x' is not a number)" in out
    assert read_manifest(tmp_path / "b")["import"]["report"]["skipped"] == [
        {
            "kind": "malformed FLASER lines",
            "count": 1,
            "first": "line 7: range: 'x' is not a number",
            "malformed": True,
        }
    ]
    assert main([*argv, str(tmp_path / "c"), "--topic", "/scan"]) == 2
    assert "the option(s) topic do not apply" in capsys.readouterr().err
    assert main(["import-scans", "--source", str(tmp_path / "none.log"), "--out", "x"]) == 2
    assert "none.log" in capsys.readouterr().err
