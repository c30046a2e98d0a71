"""Importing a recording as a dataset folder: what comes back, the summary every import ends
with (printed and in the manifest), and the import-scans command's refusals."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from recordings_for_tests import flaser_log

from lidar_nav_envs.cli import build_parser, main
from lidar_nav_envs.datasets import (
    MAX_STORED_RANGE,
    DatasetError,
    describe_import,
    import_recording,
    load_recording,
    read_manifest,
)
from lidar_nav_envs.readers import FROM_ARRAYS_EXAMPLE, RecordedScans, read_carmen

SCANS = 300
CODES = [51.14, 51.15, 51.15, 51.16]  # a scanner's runs of no-return codes ...
BESIDE = {51.09: 8, 51.1: 8}  # ... and the lone values beside them


def synthetic_ranges(seed: int = 0) -> np.ndarray:
    """300 scans of a 181-beam FLASER fan: real returns (cm) up to 45 m, 10 % codes, the lone
    values beside them, and a dead +90 degree beam reading 50 m in every scan."""
    rng = np.random.default_rng(seed)
    ranges = np.round(rng.uniform(0.5, 45.0, size=(SCANS, 181)), 2)
    missing = rng.random(ranges.shape) < 0.1
    ranges[missing] = rng.choice(CODES, size=int(missing.sum()))
    places = rng.permutation(SCANS * 180)
    ranges[:, :180].flat[places[:8]] = 51.09
    ranges[:, :180].flat[places[8:16]] = 51.1
    ranges[:, -1] = 50.0
    return ranges


def synthetic_log(path: Path, *, extra: str = "") -> Path:
    """The ranges as a CARMEN log, with poses 600 m out that float32 would round, timestamps
    of a real clock, ODOM lines after every scan and a comment; ``extra`` lines at the end."""
    ranges = synthetic_ranges()
    step = np.arange(SCANS)
    poses = np.column_stack([600.123456789 + 0.01 * step, -0.000123 * step, 0.001 * step])
    stamps = 1.2e9 + 0.0133333 * step
    scans = flaser_log(ranges, poses, stamps).splitlines()
    lines = ["# logged by a synthetic robot"]
    for number, scan in enumerate(scans):
        lines += [scan, f"ODOM 0 0 0 0 0 0 {number} host {number}"]
    path.write_text("\n".join(lines) + "\n" + extra)
    return path


def test_an_imported_folder_gives_back_what_was_read(tmp_path):
    read = read_carmen(synthetic_log(tmp_path / "run.log"))
    assert read.max_range == 51.09  # below the stored maximum: nothing is cut
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a straight line: the poses cannot be checked
        import_recording(read, tmp_path / "data", block_scans=50, max_range=MAX_STORED_RANGE)
    back = load_recording(tmp_path / "data")
    np.testing.assert_array_equal(back.ranges, read.ranges)
    np.testing.assert_array_equal(back.angles, read.angles)
    assert back.poses.dtype == np.float64 and back.timestamps.dtype == np.float64
    np.testing.assert_array_equal(back.poses, read.poses)  # float32 was 3e-5 m off at 600 m
    np.testing.assert_array_equal(back.timestamps, read.timestamps)
    assert (back.max_range, back.source) == (read.max_range, read.source)
    assert back.report == read.report
    # A recording without poses or timestamps comes back without them.
    bare = RecordedScans(ranges=read.ranges, angles=read.angles, max_range=read.max_range)
    import_recording(bare, tmp_path / "bare", block_scans=50, max_range=MAX_STORED_RANGE)
    again = load_recording(tmp_path / "bare")
    assert again.poses is None and again.timestamps is None
    np.testing.assert_array_equal(again.ranges, bare.ranges)


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = main(argv)
    assert not [w for w in caught if "lidar_nav_envs" in w.filename], "a Python warning"
    out, err = capsys.readouterr()
    return code, out, err


def test_every_import_ends_with_one_summary_printed_and_in_the_manifest(tmp_path, capsys):
    bad = "FLASER 4 1 x 3 4 0 0 0 0 0 0 1.0 h 1.0\nhello, not a message\nFLASER 181 1 2\n"
    log = synthetic_log(tmp_path / "run.log", extra=bad)
    out_folder = tmp_path / "data"
    argv = ["import-scans", "--source", str(log), "--out", str(out_folder), "--on-error", "skip"]
    code, out, err = run([*argv, "--block-scans", "50", "--max-range", "65.535"], capsys)
    assert code == 0 and err == ""
    assert out == describe_import(out_folder) + "\n"  # the summary is the manifest's
    lines = out.splitlines()
    assert lines[0] == "read 300 scans of 181 beams from run.log (maximum range 51.09 m)"
    assert lines[1] == "not read as scans: comment lines: 1; ODOM lines: 300"
    assert lines[2] == (
        "skipped as malformed: malformed FLASER lines: 2 (the first: line 602: range: 'x' is "
        "not a number); lines that are not CARMEN messages: 1 (the first: line 603: not a CARMEN "
        "message: starts with 'hello,', not with a message name such as FLASER or ODOM)"
    )
    assert lines[3].startswith("no return: no-return codes (51.09 m and up): 51.09 m x 8, ")
    assert "51.1 m x 8, 51.14 m x " in lines[3] and "51.16 m x " in lines[3]
    assert lines[4] == "no return: beam 181 (+90 deg) reads one value in every scan: 50 m x 300"
    assert lines[5].startswith("poses: no revisits, not checked (the robot never came back")
    assert lines[6].startswith(f"stored 300 scans of run.log in {out_folder}: 6 blocks of 50")
    assert len(lines) == 7
    summary = read_manifest(out_folder)["import"]
    assert summary["scans"] == 300 and summary["poses"] == lines[5].removeprefix("poses: ")
    assert [entry["count"] for entry in summary["report"]["skipped"]] == [1, 300, 2, 1]
    # The larger maximum keeps no code: nothing stored is 50 m or longer.
    stored = load_recording(out_folder).ranges
    assert stored.max() < 50.0 and np.all(stored[:, -1] == 0.0)


def test_the_default_cut_is_counted_in_the_summary(tmp_path, capsys):
    log = synthetic_log(tmp_path / "run.log")
    argv = ["import-scans", "--source", str(log), "--out", str(tmp_path / "data")]
    code, out, _ = run(argv, capsys)
    assert code == 0
    cut = int(np.count_nonzero((synthetic_ranges() >= 10.0) & (synthetic_ranges() < 50.0)))
    assert out.splitlines()[-1].endswith(
        f"ranges from 10 m up stored as no return ({cut} reading(s))"
    )


def test_killian_import_ends_with_its_summary(tmp_path, capsys):
    pytest.importorskip("rtbdata")
    code, out, _ = run(["import-scans", "--out", str(tmp_path / "real")], capsys)
    assert code == 0
    lines = out.splitlines()
    assert lines[0] == "read 3873 scans of 180 beams from killian.g2o.zip (maximum range 50 m)"
    assert "no return: at or above the stated maximum range 50 m: " in out
    assert any(line.startswith("poses: consistent: in ") for line in lines)


@pytest.mark.parametrize("value", ["70", "65.536", "0", "nan"])
def test_a_max_range_a_dataset_cannot_store_is_a_usage_error(tmp_path, capsys, value):
    log = synthetic_log(tmp_path / "run.log")
    argv = ["import-scans", "--source", str(log), "--out", str(tmp_path / "d"), "--max-range"]
    with pytest.raises(SystemExit) as exit_:
        main([*argv, value])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("lidar-nav import-scans: error: argument --max-range: expected ")
    assert not (tmp_path / "d").exists()


def test_the_help_states_the_storable_maximum():
    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command")
    help_text = commands.choices["import-scans"].format_help()
    assert f"at most {MAX_STORED_RANGE:g}" in " ".join(help_text.split())


def test_a_range_too_long_to_store_is_named_with_all_its_digits(tmp_path):
    ranges = np.full((30, 4), 5.0, dtype=np.float32)
    ranges[3, 1] = 65.5355  # rounds to 65536 mm: one too many
    poses = np.column_stack([np.arange(30) * 0.5, np.zeros(30), np.zeros(30)])
    recording = RecordedScans(ranges=ranges, angles=np.arange(4.0), max_range=70.0, poses=poses)
    with pytest.raises(
        DatasetError, match=r"1 valid range\(s\) above 65\.535 m \(the longest 65\.5355 m\)"
    ):
        import_recording(recording, tmp_path / "no", block_scans=10, max_range=70.0)


def test_an_unknown_format_is_refused_with_the_recorded_scans_example(tmp_path, capsys):
    mine = tmp_path / "mine.txt"
    mine.write_text("".join(f"{i} 0.5 0 0 1200 1300 1250\n" for i in range(5)))
    code, out, err = run(
        ["import-scans", "--source", str(mine), "--out", str(tmp_path / "d")], capsys
    )
    assert code == 2 and out == ""
    first, rest = err.split("\n", 1)
    assert first.startswith(f"lidar-nav import-scans: error: {mine}: cannot tell the format")
    assert "build a RecordedScans from its arrays" in first
    assert rest == FROM_ARRAYS_EXAMPLE


@pytest.mark.parametrize("where", ["folder", "missing"])
def test_a_folder_or_a_missing_log_is_one_line(tmp_path, capsys, where):
    source = tmp_path if where == "folder" else tmp_path / "none.log"
    code, _, err = run(
        ["import-scans", "--source", str(source), "--out", str(tmp_path / "d")], capsys
    )
    assert code == 2 and err.count("\n") == 1
    expected = "a folder, but not a ROS2 bag" if where == "folder" else "no such file or folder"
    assert err.startswith("lidar-nav import-scans: error: ") and expected in err
