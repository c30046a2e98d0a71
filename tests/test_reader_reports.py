"""What the readers pass over and what they read as no return, on synthetic files shaped like
the real ones: lines that are not scans, range tokens that are not distances, no-return codes
beside runs of codes, dead beams; missing files and folders; formats of one's own; and the pose
check where drift hides the revisits."""

from __future__ import annotations

import math
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
from recordings_for_tests import drifting, flaser_log, two_laps

from lidar_nav_envs.readers import (
    FROM_ARRAYS_EXAMPLE,
    NoReturnValues,
    PoseWarning,
    ReaderError,
    ReaderWarning,
    RecordedScans,
    SkippedLines,
    UnknownFormatError,
    check_poses,
    pose_consistency,
    read_carmen,
    read_g2o,
    read_scans,
)
from lidar_nav_envs.readers.poses import NEAR_REVISITS, REVISITS


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------------------------
# Lines that are not scans

LOG = """\
# a comment
PARAM robot_frontlaser_offset 0.0 nohost 0
ODOM 0 0 0 0 0 0 0.1 pippo 0.1

FLASER 4 1.5 2 2.25 3 0.5 0.25 0.1 9 9 9 10.5 pippo 100.5
ODOM 0 0 0 0 0 0 0.2 pippo 0.2
NEFF 30
FLASER 4 3.5 1 0.75 2.5 -0.5 1.5 -3.0 9 9 9 11.25 pippo 101.25
"""


def test_lines_that_are_not_scans_are_counted_by_kind(tmp_path):
    scans = read_carmen(write(tmp_path / "run.log", LOG), max_range=10.0)
    assert len(scans) == 2 and scans.skipped == 0
    assert scans.report.skipped == (
        SkippedLines("comment lines", 1, "line 1"),
        SkippedLines("PARAM lines", 1, "line 2"),
        SkippedLines("ODOM lines", 2, "line 3"),
        SkippedLines("blank lines", 1, "line 4"),
        SkippedLines("NEFF lines", 1, "line 7"),
    )
    assert scans.report.lines() == [
        "not read as scans: comment lines: 1; PARAM lines: 1; ODOM lines: 2; blank lines: 1; "
        "NEFF lines: 1"
    ]
    only_rl1 = read_carmen(write(tmp_path / "both.log", LOG + ROBOTLASER), messages=["ROBOTLASER1"])
    assert SkippedLines("FLASER lines (not selected by messages)", 2, "line 5") in (
        only_rl1.report.skipped
    )


ROBOTLASER = (
    "ROBOTLASER1 0 -1.570796 3.141593 1.047198 8.0 0.1 0 4 1.0 8.0 9.5 7.99 "
    "0 1.1 2.2 0.3 1.0 2.0 0.3 0 0 0 0 0 123.25 host 5.0\n"
)


@pytest.mark.parametrize("line", ["hello world 1 2 3", "12 34 56", "flaser 4 1 2 3 4"])
def test_a_line_that_is_no_carmen_message_is_malformed(tmp_path, line):
    path = write(tmp_path / "run.log", LOG + line + "\n")
    with pytest.raises(ReaderError, match=r"run\.log: line 9: not a CARMEN message: starts with"):
        read_carmen(path, max_range=10.0)
    with pytest.warns(ReaderWarning, match=r"skipped 1 malformed line\(s\); the first: line 9"):
        scans = read_carmen(path, max_range=10.0, on_error="skip")
    assert scans.skipped == 1 and len(scans) == 2
    (malformed,) = [lines for lines in scans.report.skipped if lines.malformed]
    assert malformed.kind == "lines that are not CARMEN messages" and malformed.count == 1
    assert malformed.first.startswith("line 9: not a CARMEN message: starts with")


def test_g2o_counts_its_other_records_and_the_vertices_without_a_scan(tmp_path):
    scan = (
        "ROBOTLASER1 0 -1.570796 3.141593 0.017453 50.000000 0.100000 0 180 "
        + " ".join(["1.0"] * 180)
        + " 0 0 0 0 0 0 0 0 0 0 0 0 1.0 iB21 101.0"
    )
    lines = [
        "VERTEX_SE2 0 1 2 0.5",
        scan,
        "VERTEX_SE2 1 3 4 0",  # no scan: dropped
        "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1",
        "VERTEX_SE2 2 5 6 0",
        scan.replace(" 1.0 iB21", " 2.0 iB21"),
        "VERTEX_SE2 3 7 8 0",  # no scan: dropped
        "EDGE_SE2 1 2 1 0 0 1 0 0 1 0 1",
    ]
    scans = read_g2o(write(tmp_path / "graph.g2o", "\n".join(lines) + "\n"))
    assert len(scans) == 2
    assert set(scans.report.skipped) == {
        SkippedLines("VERTEX_SE2 lines without a scan", 2, "line 3"),
        SkippedLines("EDGE_SE2 lines", 2, "line 4"),
    }
    text = "\n".join(lines) + "\n"
    with pytest.raises(
        ReaderError, match=r"junk\.g2o: line 9: not a g2o record: starts with 'junk'"
    ):
        read_g2o(write(tmp_path / "junk.g2o", text + "junk line\n"))


# ---------------------------------------------------------------------------------------------
# Range values that are not distances


def test_range_tokens_that_are_not_distances_are_no_return_and_counted(tmp_path):
    text = LOG.replace("FLASER 4 1.5 2 2.25 3", "FLASER 4 1.5 nan inf -5")
    text = text.replace("FLASER 4 3.5 1 0.75 2.5", "FLASER 4 3.5 1e9 0.75 2.5")
    for on_error in ("raise", "skip"):  # not malformed lines: read, with the values counted
        scans = read_carmen(write(tmp_path / "odd.log", text), on_error=on_error)
        np.testing.assert_array_equal(
            scans.ranges, np.float32([[1.5, 0, 0, 0], [3.5, 0, 0.75, 2.5]])
        )
        assert scans.max_range == 3.5  # not 1e9: no lidar measures that far
        assert scans.report.no_return == (
            NoReturnValues("not finite", ((math.nan, 1), (math.inf, 1)), 2, 2),
            NoReturnValues("zero or negative", ((-5.0, 1),), 1, 1),
            NoReturnValues("beyond 1000 m", ((1e9, 1),), 1, 1),
        )
    assert scans.report.lines()[1:] == [
        "no return: not finite: nan x 1, inf x 1 (2 readings in all)",
        "no return: zero or negative: -5 m x 1",
        "no return: beyond 1000 m: 1e+09 m x 1",
    ]


# ---------------------------------------------------------------------------------------------
# No-return codes: lone values beside a run of codes, dead beams


def coded_ranges(rng, codes, beside, *, longest=45.0, scans=300, beams=181) -> np.ndarray:
    """Real returns (cm) up to ``longest``, 10 % of the beams reading one of the ``codes`` and
    the values ``beside`` (value: readings) at random places."""
    ranges = np.round(rng.uniform(0.5, longest, size=(scans, beams)), 2)
    missing = rng.random(ranges.shape) < 0.1
    ranges[missing] = rng.choice(codes, size=int(missing.sum()))
    places = rng.permutation(ranges.size)
    start = 0
    for value, count in beside.items():
        ranges.flat[places[start : start + count]] = value
        start += count
    return ranges


@pytest.mark.parametrize(
    ("codes", "beside", "threshold"),
    [
        ([51.14, 51.15, 51.15, 51.16], {51.09: 8, 51.10: 8}, 51.09),  # one scanner's logs
        ([81.91], {81.83: 5}, 81.83),  # a SICK error code beside SICK's "no echo"
    ],
)
def test_lone_values_beside_a_run_of_codes_are_no_return(tmp_path, codes, beside, threshold):
    ranges = coded_ranges(np.random.default_rng(3), codes, beside)
    scans = read_scans(write(tmp_path / "codes.log", flaser_log(ranges)))
    assert scans.max_range == threshold
    coded = np.isin(ranges, [*codes, *beside])
    np.testing.assert_array_equal(scans.ranges == 0.0, coded)
    np.testing.assert_array_equal(scans.ranges[~coded], np.float32(ranges[~coded]))
    (reason,) = scans.report.no_return
    assert reason.reason == f"no-return codes ({threshold:g} m and up)"
    assert {value: count for value, count in reason.values if value in beside} == beside
    assert reason.readings == int(coded.sum())


@pytest.mark.parametrize(
    ("longest", "beside"),
    [
        (45.0, {49.66: 1, 49.71: 4, 49.76: 1, 49.91: 1}),  # ACES: long returns, mostly once
        (49.7, {49.8: 3, 49.9: 3}),  # repeated, but the real returns reach up to them
    ],
)
def test_long_real_returns_below_the_codes_are_kept(tmp_path, longest, beside):
    ranges = coded_ranges(np.random.default_rng(4), [50.0], beside, longest=longest)
    scans = read_carmen(write(tmp_path / "aces.log", flaser_log(ranges)))
    assert scans.max_range == 50.0
    np.testing.assert_array_equal(scans.ranges == 0.0, ranges == 50.0)


def test_a_beam_constant_at_a_far_value_is_a_dead_beam(tmp_path):
    ranges = coded_ranges(np.random.default_rng(5), [81.91], {}, scans=120)
    ranges[:, -1] = 50.0  # the +90 degree beam reads 50.000 m in every scan
    ranges[:, 0] = 0.3  # part of the robot in view of the -90 degree beam: a real return
    ranges[::7, 0] = 81.91
    scans = read_scans(write(tmp_path / "dead.log", flaser_log(ranges)))
    assert scans.max_range == 81.91
    assert np.all(scans.ranges[:, -1] == 0.0)
    np.testing.assert_array_equal(
        scans.ranges[:, 0], np.float32(np.where(ranges[:, 0] == 0.3, 0.3, 0))
    )
    np.testing.assert_array_equal(scans.ranges[:, 1:-1] == 0, ranges[:, 1:-1] == 81.91)
    assert scans.report.no_return[-1] == NoReturnValues(
        "beam 181 (+90 deg) reads one value in every scan", ((50.0, 120),), 120, 1
    )
    # A robot that stands still: every beam is constant, and every range is kept.
    still = np.tile(np.round(np.random.default_rng(6).uniform(0.5, 40.0, 181), 2), (30, 1))
    standing = read_carmen(write(tmp_path / "still.log", flaser_log(still)))
    assert standing.valid_fraction == 1.0 and not standing.report.no_return


# ---------------------------------------------------------------------------------------------
# Missing files, folders, formats of one's own


@pytest.mark.parametrize(("reader", "what"), [(read_carmen, "CARMEN log"), (read_g2o, "g2o file")])
def test_a_missing_file_or_a_folder_is_refused_in_words(tmp_path, reader, what):
    with pytest.raises(FileNotFoundError, match=rf"^no such {what}: .*none\.log$"):
        reader(tmp_path / "none.log")
    with pytest.raises(ReaderError, match=rf"is a folder, not a {what} file$"):
        reader(tmp_path)


def test_a_format_of_ones_own_is_refused_pointing_at_recorded_scans(tmp_path, monkeypatch):
    # One line per scan: timestamp, odometry x y yaw, then 682 ranges in millimetres.
    rng = np.random.default_rng(7)
    count = 300
    odometry = np.column_stack([np.arange(count) * 0.1, np.zeros(count), np.zeros(count)])
    millimetres = rng.integers(20, 5600, size=(count, 682))
    rows = np.column_stack([1e9 + 0.1 * np.arange(count), odometry, millimetres])
    path = tmp_path / "mine.txt"
    np.savetxt(path, rows, fmt="%.6f")
    with pytest.raises(UnknownFormatError) as refused:
        read_scans(path)
    problem, example = str(refused.value).split("\n", 1)
    assert problem.startswith(f"{path}: cannot tell the format") and "RecordedScans" in problem
    assert example == FROM_ARRAYS_EXAMPLE and len(example.splitlines()) == 3
    # The example does what it says, on the arrays of that file.
    monkeypatch.chdir(tmp_path)
    data = np.loadtxt(path)
    arrays = {
        "ranges": data[:, 4:] / 1000.0,
        "angles": np.radians(np.linspace(-120.0, 120.0, 682)),
        "poses": data[:, 1:4],
        "t": data[:, 0],
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PoseWarning)  # a straight line: no revisits
        exec(
            textwrap.dedent(example),
            {"lidar_nav_envs": __import__("lidar_nav_envs.datasets")},
            arrays,
        )
    from lidar_nav_envs.datasets import load_recording

    back = load_recording(tmp_path / "data" / "mine")
    np.testing.assert_array_equal(back.ranges, np.float32(arrays["ranges"]))
    np.testing.assert_array_equal(back.timestamps, arrays["t"])


# ---------------------------------------------------------------------------------------------
# Pose check: revisits hidden by drift, and recordings without any


@pytest.fixture(scope="module")
def laps():
    return two_laps()


def test_corrected_poses_of_near_revisits_pass(laps):
    consistency = pose_consistency(laps)  # the laps are 1.2 m apart: near revisits only
    assert consistency.search == NEAR_REVISITS and consistency.revisits > 10
    assert consistency.verdict == "consistent" and consistency.misaligned_fraction < 0.2


@pytest.mark.parametrize("degrees_per_metre", [0.3, 0.5, 1.0])
def test_heading_drift_is_found_even_where_it_hides_the_revisits(laps, degrees_per_metre):
    odometry = RecordedScans(
        ranges=laps.ranges,
        angles=laps.angles,
        max_range=laps.max_range,
        poses=drifting(laps.poses, degrees_per_metre),
        source=laps.source,
    )
    consistency = pose_consistency(odometry)
    assert consistency.odometry_like and consistency.verdict == "like raw odometry"
    assert consistency.search in (REVISITS, NEAR_REVISITS)
    with pytest.raises(ReaderError, match=r"two-laps: the poses look like raw odometry: in \d+"):
        check_poses(odometry, action="raise", what="this test")


def test_a_single_pass_is_not_checked_and_says_so(laps):
    single = laps.subset(np.arange(80))  # 20 m along the first lap's first side
    consistency = pose_consistency(single)
    assert not consistency.checked and consistency.verdict == "no revisits, not checked"
    assert consistency.describe().startswith("no revisits, not checked (the robot never came")
    for action in ("raise", "warn"):
        with pytest.warns(
            PoseWarning, match=r"two-laps: the poses could not be checked: the robot"
        ):
            check_poses(single, action=action, what="this test")
