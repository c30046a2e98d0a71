"""Readers of real recordings: exact hand-written files of every format, malformed input, and
the real logs in ../shared/data/real-scans/ (skipped where absent) and Killian Court."""

from __future__ import annotations

import gzip
import math
import struct
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from recordings_for_tests import drifting, flaser_line

from lidar_nav_envs.readers import (
    PoseConsistency,
    PoseWarning,
    ReaderError,
    ReaderWarning,
    RecordedScans,
    check_poses,
    flaser_geometry,
    load_killian,
    no_return_threshold,
    pose_consistency,
    read_carmen,
    read_g2o,
    read_rosbag,
    read_scans,
    ros1_records,
    rosbag,
)
from lidar_nav_envs.sensor import INVALID_RANGE

REAL_SCANS = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-scans"

# ---------------------------------------------------------------------------------------------
# CARMEN

# Two FLASER scans of 4 beams (at -90, -30, 30, 90 deg: a beam count outside CARMEN's SICK
# table spans the 180 degrees); 81.83 is the no-return code (the
# largest range in the file), -1 and nan are no return too. The corrected pose comes first,
# then the raw odometry (different on purpose), then timestamp, host, logger timestamp.
CARMEN_LOG = """\
# message formats defined: PARAM SYNC ODOM FLASER
PARAM robot_frontlaser_offset 0.0 nohost 0
ODOM 0 0 0 0 0 0 0.1 pippo 0.1
FLASER 4 1.5 81.83 2.25 -1 0.5 0.25 0.1 9 9 9 10.5 pippo 100.5
NEFF 30
FLASER 4 3 nan 0.75 81.83 -0.5 1.5 -3.0 9 9 9 11.25 pippo 101.25
"""
CARMEN_RANGES = [[1.5, 0.0, 2.25, 0.0], [3.0, 0.0, 0.75, 0.0]]
CARMEN_POSES = [[0.5, 0.25, 0.1], [-0.5, 1.5, -3.0]]
CARMEN_ANGLES_DEG = [-90.0, -30.0, 30.0, 90.0]


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_carmen_flaser_exact_ranges_angles_poses_times(tmp_path):
    scans = read_carmen(write(tmp_path / "run.log", CARMEN_LOG))
    assert len(scans) == 2
    assert scans.ranges.dtype == np.float32 and scans.ranges.shape == (2, 4)
    np.testing.assert_array_equal(scans.ranges, np.float32(CARMEN_RANGES))
    np.testing.assert_allclose(np.degrees(scans.angles), CARMEN_ANGLES_DEG, atol=1e-12)
    np.testing.assert_array_equal(scans.poses, CARMEN_POSES)
    np.testing.assert_array_equal(scans.timestamps, [10.5, 11.25])
    assert scans.max_range == 81.83
    assert scans.source == "run.log" and scans.skipped == 0
    config = scans.lidar_config()
    assert (config.num_beams, config.max_range, config.min_range) == (4, 81.83, 0.0)
    assert config.fov_deg == pytest.approx(180.0)
    assert config.mount_yaw_deg == pytest.approx(0.0, abs=1e-12)
    assert config.noiseless
    np.testing.assert_allclose(config.beam_angles, scans.angles, rtol=0, atol=1e-12)


def test_carmen_max_range_argument_invalidates_at_and_above_it(tmp_path):
    scans = read_carmen(write(tmp_path / "run.log", CARMEN_LOG), max_range=2.25)
    np.testing.assert_array_equal(scans.ranges, [[1.5, 0, 0, 0], [0, 0, 0.75, 0]])
    assert scans.max_range == 2.25


ROBOTLASER_LINE = (
    # type start fov res maxrange accuracy remission_mode n ranges
    "ROBOTLASER1 0 -1.570796 3.141593 1.047198 8.0 0.1 0 4 1.0 8.0 9.5 7.99 "
    # 2 remissions, laser pose, robot pose (different), tv rv fsafety ssafety turnaxis
    "2 0.5 0.5 1.1 2.2 0.3 1.0 2.0 0.3 0 0 0 0 0 "
    # timestamp host logger_timestamp
    "123.25 host 5.0"
)


def test_carmen_robotlaser1_uses_stated_geometry_and_laser_pose(tmp_path):
    scans = read_carmen(write(tmp_path / "rl.log", ROBOTLASER_LINE + "\n"))
    # start and resolution (printed with 6 decimals) are taken as exactly -90 and 60 deg.
    np.testing.assert_allclose(np.degrees(scans.angles), CARMEN_ANGLES_DEG, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(scans.ranges, np.float32([[1.0, 0.0, 0.0, 7.99]]))
    assert scans.max_range == 8.0
    np.testing.assert_array_equal(scans.poses, [[1.1, 2.2, 0.3]])
    np.testing.assert_array_equal(scans.timestamps, [123.25])


def test_carmen_messages_option_selects_the_message_kind(tmp_path):
    path = write(tmp_path / "both.log", CARMEN_LOG + ROBOTLASER_LINE + "\n")
    assert len(read_carmen(path)) == 3  # same geometry: both kinds are read
    assert len(read_carmen(path, messages=["ROBOTLASER1"])) == 1
    flaser = read_carmen(path, messages=["FLASER"], max_range=81.83)
    np.testing.assert_array_equal(flaser.ranges, np.float32(CARMEN_RANGES))
    with pytest.raises(ValueError, match="messages"):
        read_carmen(path, messages=["ODOM"])


def test_gzipped_and_plain_carmen_give_identical_scans(tmp_path):
    plain = read_carmen(write(tmp_path / "run.log", CARMEN_LOG))
    packed = tmp_path / "run.dat"  # gzip is told by its magic bytes, not by the suffix
    packed.write_bytes(gzip.compress(CARMEN_LOG.encode()))
    zipped = read_carmen(packed)
    for name in ("ranges", "angles", "poses", "timestamps"):
        np.testing.assert_array_equal(getattr(zipped, name), getattr(plain, name))
    assert zipped.max_range == plain.max_range and zipped.source == "run.dat"


BAD_CARMEN_LINES = {
    "beam count disagrees": ("FLASER 5 1 2 3 4 0 0 0 0 0 0 1.0 h 1.0", "needs 16 fields"),
    "too few fields": ("FLASER 4 1 2", "needs 15 fields"),
    "not a number": ("FLASER 4 1 x 3 4 0 0 0 0 0 0 1.0 h 1.0", "'x' is not a number"),
    "n not an integer": ("FLASER 4.5 1 2 3 4 0 0 0 0 0 0 1.0 h 1.0", "not an integer"),
    "no beams": ("FLASER 0 0 0 0 0 0 0 1.0 h 1.0", "not positive"),
    "pose not finite": ("FLASER 4 1 2 3 4 inf 0 0 0 0 0 1.0 h 1.0", "pose is not finite"),
    "robotlaser too short": ("ROBOTLASER1 0 -1.57 3.14 0.785 8.0 0.1 0 4 1 2", "too few fields"),
}


@pytest.mark.parametrize("case", sorted(BAD_CARMEN_LINES))
def test_malformed_carmen_line_raises_naming_file_and_line(tmp_path, case):
    bad, reason = BAD_CARMEN_LINES[case]
    lines = CARMEN_LOG.splitlines()
    lines.insert(4, bad)  # becomes line 5
    path = write(tmp_path / "bad.log", "\n".join(lines) + "\n")
    with pytest.raises(ReaderError, match=rf"bad\.log: line 5: .*{reason}"):
        read_carmen(path)


def test_skip_mode_skips_and_counts_malformed_lines_with_one_warning(tmp_path):
    lines = CARMEN_LOG.splitlines()
    lines.insert(4, BAD_CARMEN_LINES["not a number"][0])
    lines.append(BAD_CARMEN_LINES["beam count disagrees"][0])
    path = write(tmp_path / "bad.log", "\n".join(lines) + "\n")
    with pytest.warns(
        ReaderWarning, match=r"skipped 2 malformed line\(s\); the first: line 5"
    ) as w:
        scans = read_carmen(path, on_error="skip")
    assert len([r for r in w if issubclass(r.category, ReaderWarning)]) == 1
    assert scans.skipped == 2 and len(scans) == 2
    np.testing.assert_array_equal(scans.ranges, np.float32(CARMEN_RANGES))


def test_no_warning_without_skipped_lines(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReaderWarning)
        assert read_carmen(write(tmp_path / "ok.log", CARMEN_LOG), on_error="skip").skipped == 0


@pytest.mark.parametrize("on_error", ["raise", "skip"])
def test_mixed_beam_counts_raise_naming_the_line(tmp_path, on_error):
    text = CARMEN_LOG + "FLASER 2 1 2 0 0 0 0 0 0 12.0 h 12.0\n"
    path = write(tmp_path / "mixed.log", text)
    with pytest.raises(ReaderError, match=r"mixed\.log: line 7: scan has 2 beams.*line 4"):
        read_carmen(path, on_error=on_error)


def test_empty_file_and_file_without_scans_fail_clearly(tmp_path):
    with pytest.raises(ReaderError, match=r"empty\.log: empty file"):
        read_carmen(write(tmp_path / "empty.log", ""))
    with pytest.raises(ReaderError, match=r"odom\.log: no FLASER or ROBOTLASER1 scans"):
        read_carmen(write(tmp_path / "odom.log", "ODOM 0 0 0 0 0 0 0.1 pippo 0.1\n"))
    packed = tmp_path / "empty.log.gz"
    packed.write_bytes(gzip.compress(b""))
    with pytest.raises(ReaderError, match=r"empty\.log\.gz: no FLASER"):
        read_carmen(packed)


@pytest.mark.parametrize("keep", [0.5, 0.98])
def test_truncated_gzip_fails_naming_the_file(tmp_path, keep):
    data = gzip.compress((CARMEN_LOG * 20).encode())
    path = tmp_path / "cut.log.gz"
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(ReaderError, match=r"cut\.log\.gz: truncated or corrupt"):
        read_carmen(path)
    with pytest.raises(ReaderError, match=r"cut\.log\.gz: truncated or corrupt"):
        read_carmen(path, on_error="skip")


def test_on_error_must_be_raise_or_skip(tmp_path):
    with pytest.raises(ValueError, match="on_error"):
        read_carmen(write(tmp_path / "run.log", CARMEN_LOG), on_error="ignore")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# g2o


def robotlaser(ranges, laser=(0, 0, 0), robot=(0, 0, 0), stamp=1.0) -> str:
    values = " ".join(str(r) for r in ranges)
    poses = " ".join(str(v) for v in (*laser, *robot))
    return (
        f"ROBOTLASER1 0 -1.570796 3.141593 0.017453 50.000000 0.100000 0 {len(ranges)} {values}"
        f" 0 {poses} 0 0 0 0 0 {stamp} iB21 {stamp + 100}"
    )


def beams(*values: float) -> list[float]:
    """180 beams: the given values first, then 1.0."""
    return [*values, *([1.0] * (180 - len(values)))]


G2O_TEXT = "\n".join(
    [
        "VERTEX_SE2 0 1.0 2.0 0.5",
        robotlaser(beams(1.27, 50.01, 51.2, 49.99), laser=(7, 7, 0.1), robot=(7, 7, 0.1)),
        "VERTEX_SE2 1 3.0 4.0 1.5707963267948966",
        # the laser sits 0.1 m ahead of the robot centre
        robotlaser(beams(2.5), laser=(0.1, 0.0, 0.0), robot=(0.0, 0.0, 0.0), stamp=2.0),
        "VERTEX_SE2 2 9.0 9.0 0.0",  # no scan: dropped
        "EDGE_SE2 1 2 0.5 0 0 500 0 0 500 0 5000",
        "EDGE_SE2 0 1 0.5 0 0 500 0 0 500 0 5000",
        "VERTEX_SE2 3 5.0 6.0 -0.25",
        robotlaser(beams(0.0, -1.0), stamp=3.0),
        "",
    ]
)


def check_g2o_scans(scans: RecordedScans) -> None:
    assert len(scans) == 3 and scans.num_beams == 180 and scans.max_range == 50.0
    np.testing.assert_array_equal(scans.ranges[0, :5], np.float32([1.27, 0.0, 0.0, 49.99, 1.0]))
    np.testing.assert_array_equal(scans.ranges[1, :2], np.float32([2.5, 1.0]))
    np.testing.assert_array_equal(scans.ranges[2, :3], np.float32([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(np.degrees(scans.angles), np.arange(-90.0, 90.0), atol=1e-12)
    expected = [[1.0, 2.0, 0.5], [3.0, 4.1, math.pi / 2], [5.0, 6.0, -0.25]]
    np.testing.assert_allclose(scans.poses, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(scans.timestamps, [1.0, 2.0, 3.0])


def test_g2o_pairs_vertices_with_scans_and_ignores_edges(tmp_path):
    scans = read_g2o(write(tmp_path / "graph.g2o", G2O_TEXT))
    check_g2o_scans(scans)
    assert scans.source == "graph.g2o" and scans.skipped == 0


def test_g2o_in_a_zip_archive_with_macos_junk(tmp_path):
    path = tmp_path / "graph.g2o.zip"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("__MACOSX/._graph.g2o", b"\x00\x05\x16\x07Mac OS X")
        archive.writestr("graph.g2o", G2O_TEXT)
    scans = read_g2o(path)
    check_g2o_scans(scans)
    assert scans.source == "graph.g2o.zip"
    two = tmp_path / "two.zip"
    with zipfile.ZipFile(two, "w") as archive:
        archive.writestr("a.g2o", G2O_TEXT)
        archive.writestr("b.g2o", G2O_TEXT)
    with pytest.raises(ReaderError, match=r"two\.zip: expected one \.g2o file"):
        read_g2o(two)


def test_g2o_scan_without_vertex_is_malformed(tmp_path):
    text = G2O_TEXT + robotlaser(beams(), stamp=4.0) + "\n"  # line 10, after vertex 3's scan
    path = write(tmp_path / "graph.g2o", text)
    with pytest.raises(ReaderError, match=r"graph\.g2o: line 10: ROBOTLASER1 without a VERTEX"):
        read_g2o(path)
    with pytest.warns(ReaderWarning, match="skipped 1"):
        scans = read_g2o(path, on_error="skip")
    assert scans.skipped == 1 and len(scans) == 3


def test_g2o_malformed_vertex_skips_it_with_its_scan(tmp_path):
    text = G2O_TEXT.replace("VERTEX_SE2 1 3.0 4.0", "VERTEX_SE2 1 3.0 four")
    path = write(tmp_path / "graph.g2o", text)
    with pytest.raises(ReaderError, match=r"line 3: vertex pose: 'four' is not a number"):
        read_g2o(path)
    with pytest.warns(ReaderWarning, match="skipped 2"):
        scans = read_g2o(path, on_error="skip")
    assert scans.skipped == 2 and len(scans) == 2
    np.testing.assert_array_equal(scans.timestamps, [1.0, 3.0])


def test_g2o_beam_count_disagreeing_with_n_raises(tmp_path):
    text = G2O_TEXT.replace(" 0 180 2.5 ", " 0 179 2.5 ")
    with pytest.raises(
        ReaderError, match=r"line 4: ROBOTLASER1 with n=179 beams: the remission count"
    ):
        read_g2o(write(tmp_path / "graph.g2o", text))


def test_g2o_without_scans_fails(tmp_path):
    with pytest.raises(ReaderError, match=r"poses\.g2o: no VERTEX_SE2 \+ ROBOTLASER1 scans"):
        read_g2o(write(tmp_path / "poses.g2o", "VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 1 1 0 0\n"))


# ---------------------------------------------------------------------------------------------
# ROS bags

ROS_RANGES = [1.0, 2.0, math.inf, 6.0, 0.05, math.nan, 5.0]
ROS_EXPECTED = np.float32([1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 5.0])  # valid: [0.1, 5.0], finite


def laser_scan(typestore, stamp: float, *, ranges=ROS_RANGES, angle_min=-1.5, increment=0.5):
    types = typestore.types
    sec = int(stamp)
    time = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((stamp - sec) * 1e9))
    header_type = types["std_msgs/msg/Header"]
    ros1 = "seq" in header_type.__dataclass_fields__
    header = (
        header_type(seq=0, stamp=time, frame_id="laser")
        if ros1
        else header_type(stamp=time, frame_id="laser")
    )
    return types["sensor_msgs/msg/LaserScan"](
        header=header,
        angle_min=angle_min,
        angle_max=angle_min + increment * (len(ranges) - 1),
        angle_increment=increment,
        time_increment=0.0,
        scan_time=0.1,
        range_min=0.1,
        range_max=5.0,
        ranges=np.array(ranges, dtype=np.float32),
        intensities=np.array([], dtype=np.float32),
    )


def write_ros1_bag(path: Path, scans=None) -> Path:
    """A ROS1 bag with LaserScans on /scan (header stamps 20.25 and 20.5, bag times later) and
    a Header on /other."""
    pytest.importorskip("rosbags")
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC)
    scans = scans or [laser_scan(typestore, 20.25), laser_scan(typestore, 20.5)]
    with Writer(path) as writer:
        conn = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=typestore)
        other = writer.add_connection("/other", "std_msgs/msg/Header", typestore=typestore)
        for i, msg in enumerate(scans):
            time = 30_000_000_000 + i * 100_000_000
            writer.write(conn, time, typestore.serialize_ros1(msg, "sensor_msgs/msg/LaserScan"))
            writer.write(other, time, typestore.serialize_ros1(msg.header, "std_msgs/msg/Header"))
    return path


def check_ros_scans(scans: RecordedScans) -> None:
    assert len(scans) == 2 and scans.num_beams == 7
    np.testing.assert_array_equal(scans.ranges, np.stack([ROS_EXPECTED, ROS_EXPECTED]))
    np.testing.assert_allclose(scans.angles, -1.5 + 0.5 * np.arange(7), rtol=0, atol=1e-12)
    assert scans.max_range == 5.0 and scans.poses is None
    np.testing.assert_allclose(scans.timestamps, [20.25, 20.5], rtol=0, atol=1e-9)
    config = scans.lidar_config()
    assert config.fov_deg == pytest.approx(math.degrees(3.0))
    assert config.mount_yaw_deg == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(config.beam_angles, scans.angles, rtol=0, atol=1e-9)


def test_ros1_bag_laser_scans(tmp_path):
    scans = read_rosbag(write_ros1_bag(tmp_path / "tiny.bag"))
    check_ros_scans(scans)
    assert scans.source == "tiny.bag"


def test_ros2_bag_laser_scans(tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(tmp_path / "tiny2", version=9) as writer:
        conn = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=typestore)
        for i, stamp in enumerate((20.25, 20.5)):
            raw = typestore.serialize_cdr(laser_scan(typestore, stamp), "sensor_msgs/msg/LaserScan")
            writer.write(conn, 30_000_000_000 + i, raw)
    check_ros_scans(read_rosbag(tmp_path / "tiny2"))
    check_ros_scans(read_scans(tmp_path / "tiny2"))


def test_clockwise_laser_scan_is_put_in_counter_clockwise_order(tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC)
    scans = [
        laser_scan(typestore, t, ranges=[1.0, 2.0, 3.0], angle_min=0.5, increment=-0.5)
        for t in (1.0, 2.0)
    ]
    read = read_rosbag(write_ros1_bag(tmp_path / "cw.bag", scans))
    np.testing.assert_allclose(read.angles, [-0.5, 0.0, 0.5], atol=1e-12)
    np.testing.assert_array_equal(read.ranges[0], [3.0, 2.0, 1.0])


def test_missing_topic_lists_the_topics_present(tmp_path):
    path = write_ros1_bag(tmp_path / "tiny.bag")
    with pytest.raises(
        ReaderError,
        match=r"tiny\.bag: no topic '/laser'; topics present: "
        r"/other \(std_msgs/msg/Header\), /scan \(sensor_msgs/msg/LaserScan\)",
    ):
        read_rosbag(path, topic="/laser")
    with pytest.raises(ReaderError, match=r"tiny\.bag: topic '/other' has type std_msgs/msg/He"):
        read_rosbag(path, topic="/other")


def index_records(data: bytes) -> list[int]:
    """Byte offsets of the data-length fields of the index-data records of a ROS1 bag."""
    offsets, pos = [], len(b"#ROSBAG V2.0\n")
    while pos < len(data):
        (header_size,) = struct.unpack_from("<I", data, pos)
        header = data[pos + 4 : pos + 4 + header_size]
        length_at = pos + 4 + header_size
        (data_size,) = struct.unpack_from("<I", data, length_at)
        if b"\x04\x00\x00\x00op=\x04" in header:
            offsets.append(length_at)
        pos = length_at + 4 + data_size
    return offsets


def test_bag_with_wrong_index_lengths_of_early_rosbag_is_read_without_index(tmp_path):
    # Bags of 2010 (the CCNY laser_scan_matcher demo) state 20 instead of 12 bytes per index
    # entry; rosbags 0.11 rejects them with a bare AssertionError.
    good = write_ros1_bag(tmp_path / "good.bag")
    data = bytearray(good.read_bytes())
    offsets = index_records(bytes(data))
    assert offsets
    for at in offsets:
        (size,) = struct.unpack_from("<I", data, at)
        struct.pack_into("<I", data, at, size // 12 * 20)
    old = tmp_path / "old.bag"
    old.write_bytes(bytes(data))
    check_ros_scans(read_rosbag(old))


def test_fallback_reader_matches_rosbags(tmp_path, monkeypatch):
    path = write_ros1_bag(tmp_path / "tiny.bag")
    from rosbags.highlevel import AnyReader

    def reject(self):
        raise AssertionError

    monkeypatch.setattr(AnyReader, "__enter__", reject)
    check_ros_scans(read_rosbag(path))
    with pytest.raises(ReaderError, match=r"no topic '/laser'; topics present: /other"):
        read_rosbag(path, topic="/laser")


def test_unreadable_bags_fail_naming_the_file_with_the_cause_chained(tmp_path):
    pytest.importorskip("rosbags")
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x07\x00\x00\x00garbage")
    with pytest.raises(ReaderError, match=r"broken\.bag: rosbags cannot read") as info:
        read_rosbag(broken)
    assert info.value.__cause__ is not None
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all")
    with pytest.raises(ReaderError, match=r"junk\.bag: rosbags cannot read") as info:
        read_rosbag(junk)
    assert info.value.__cause__ is not None
    with pytest.raises(FileNotFoundError, match=r"nothere\.bag"):
        read_rosbag(tmp_path / "nothere.bag")


# ---------------------------------------------------------------------------------------------
# Dispatch, Killian, RecordedScans


def test_read_scans_dispatches_by_content_then_suffix(tmp_path):
    carmen = tmp_path / "carmen.txt"
    carmen.write_bytes(gzip.compress(CARMEN_LOG.encode()))
    np.testing.assert_array_equal(read_scans(carmen).ranges, np.float32(CARMEN_RANGES))
    graph = write(tmp_path / "graph.txt", G2O_TEXT)
    check_g2o_scans(read_scans(graph))
    archive = tmp_path / "graph.bin"
    with zipfile.ZipFile(archive, "w") as handle:
        handle.writestr("graph.g2o", G2O_TEXT)
    check_g2o_scans(read_scans(archive))
    check_ros_scans(read_scans(write_ros1_bag(tmp_path / "tiny.dat")))
    assert len(read_scans(write(tmp_path / "rl.txt", ROBOTLASER_LINE + "\n"))) == 1
    assert read_scans(write(tmp_path / "run.log", CARMEN_LOG), max_range=2.25).max_range == 2.25
    with pytest.raises(ReaderError, match=r"notes\.txt: cannot tell the format"):
        read_scans(write(tmp_path / "notes.txt", "hello\n"))


def test_killian_needs_rtb_data(monkeypatch):
    from gymnasium.error import DependencyNotInstalled

    monkeypatch.setitem(sys.modules, "rtbdata", None)
    with pytest.raises(DependencyNotInstalled, match=r"pip install 'lidar-nav-envs\[real\]'"):
        load_killian()


@pytest.fixture(scope="module")
def killian() -> RecordedScans:
    pytest.importorskip("rtbdata")
    return load_killian()


def test_killian_court(killian):
    assert len(killian) == 3873 and killian.num_beams == 180 and killian.max_range == 50.0
    assert killian.source == "killian.g2o.zip" and killian.skipped == 0
    assert np.all(killian.ranges < 50.0)  # no-return 50.01..51.2 m became INVALID_RANGE
    assert np.count_nonzero(killian.ranges == INVALID_RANGE) >= 9688  # the 50.01+ values
    assert killian.valid_fraction > 0.95
    np.testing.assert_allclose(np.degrees(killian.angles), np.arange(-90, 90), rtol=0, atol=1e-12)
    assert killian.poses is not None and np.all(np.isfinite(killian.poses))
    np.testing.assert_array_equal(killian.poses[0], [1.96, 37.867, -2.01239])
    np.testing.assert_array_equal(killian.ranges[0, :3], np.float32([1.27, 1.32, 1.32]))
    assert killian.timestamps is not None and killian.timestamps[0] == 1031745824.658
    np.testing.assert_allclose(killian.lidar_config().beam_angles, killian.angles, atol=1e-9)


def test_recorded_scans_helpers(tmp_path):
    scans = read_carmen(write(tmp_path / "run.log", CARMEN_LOG))
    assert not scans.ranges.flags.writeable and not scans.angles.flags.writeable
    with pytest.raises(ValueError):
        scans.ranges[0, 0] = 1.0
    second = scans.subset([1])
    assert len(second) == 1
    np.testing.assert_array_equal(second.poses, [CARMEN_POSES[1]])
    assert len(scans.subset([])) == 0 and len(scans.subset(np.array([True, False]))) == 1
    doubled = scans.with_ranges(scans.ranges * 2)
    np.testing.assert_array_equal(doubled.ranges, scans.ranges * 2)
    assert doubled.poses is scans.poses
    short = scans.with_max_range(2.0)
    np.testing.assert_array_equal(short.ranges, [[1.5, 0, 0, 0], [0, 0, 0.75, 0]])
    with pytest.raises(ValueError, match="max_range"):
        scans.with_max_range(100.0)
    with pytest.raises(ValueError, match="ranges must be finite and in"):
        scans.with_ranges(np.full((2, 4), 90.0))
    with pytest.raises(ValueError, match="shape"):
        scans.with_ranges(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="poses"):
        RecordedScans(ranges=np.ones((2, 4)), angles=scans.angles, max_range=5, poses=np.ones(3))
    with pytest.raises(ValueError, match="strictly increasing"):
        RecordedScans(ranges=np.ones((1, 4)), angles=scans.angles[::-1], max_range=5)


def test_lidar_config_of_a_full_circle_and_an_off_centre_fan():
    n = 8
    full = RecordedScans(
        ranges=np.ones((1, n)), angles=-math.pi + 2 * math.pi / n * np.arange(n), max_range=4
    )
    config = full.lidar_config()
    assert config.fov_deg == 360.0 and config.mount_yaw_deg == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(config.beam_angles, full.angles, rtol=0, atol=1e-9)
    fan = RecordedScans(ranges=np.ones((1, 3)), angles=np.array([0.1, 0.3, 0.5]), max_range=4)
    config = fan.lidar_config()
    assert config.fov_deg == pytest.approx(math.degrees(0.4))
    assert config.mount_yaw_deg == pytest.approx(math.degrees(0.3))
    np.testing.assert_allclose(config.beam_angles, fan.angles, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# The real recordings in ../shared/data/real-scans/ (never copied into the repository)

REAL_FILES = {
    # file: (scans, beams, poses expected, max range)
    "intel-corrected.log.gz": (910, 180, True, 81.83),
    "freiburg-079-corrected.log.gz": (4791, 360, True, 81.91),
    "aces-corrected.log.gz": (440, 180, True, 50.0),
    "laser_scan_matcher_demo.bag": (360, 681, False, None),
}
_REAL_CACHE: dict[str, RecordedScans] = {}


@pytest.fixture(scope="module", params=sorted(REAL_FILES))
def real(request) -> tuple[str, RecordedScans]:
    name = request.param
    path = REAL_SCANS / name
    if not path.is_file():
        pytest.skip(f"{path} is not available")
    if name.endswith(".bag"):
        pytest.importorskip("rosbags")
    if name not in _REAL_CACHE:
        _REAL_CACHE[name] = read_scans(path)
    return name, _REAL_CACHE[name]


def test_real_recordings(real):
    name, scans = real
    count, num_beams, has_poses, max_range = REAL_FILES[name]
    assert (len(scans), scans.num_beams, scans.skipped) == (count, num_beams, 0)
    assert scans.source == name
    assert scans.valid_fraction > 0.5
    assert np.all(scans.ranges < scans.max_range) or name.endswith(".bag")
    config = scans.lidar_config()
    assert config.num_beams == num_beams and config.max_range == scans.max_range
    np.testing.assert_allclose(config.beam_angles, scans.angles, rtol=0, atol=1e-9)
    assert scans.timestamps is not None and np.all(np.isfinite(scans.timestamps))
    if has_poses:
        assert scans.poses is not None and np.all(np.isfinite(scans.poses))
        assert scans.max_range == max_range
        # CARMEN FLASER with 180 or 360 beams: from -90 deg in 1 or 0.5 deg steps (the last
        # beam of the 181 or 361 of the scanner dropped).
        step = 180.0 / num_beams
        expected = -90.0 + step * np.arange(num_beams)
        np.testing.assert_allclose(np.degrees(scans.angles), expected, rtol=0, atol=1e-9)
        assert not pose_consistency(scans).odometry_like  # corrected poses
    else:
        assert scans.poses is None
        span = math.degrees(scans.angles[-1] - scans.angles[0])
        assert span == pytest.approx(239.0, abs=0.5)
        assert np.median(np.diff(scans.timestamps)) == pytest.approx(0.1, abs=0.02)


def test_real_bag_fails_clearly_without_the_index_walk(monkeypatch):
    path = REAL_SCANS / "laser_scan_matcher_demo.bag"
    if not path.is_file():
        pytest.skip(f"{path} is not available")
    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader

    try:
        with AnyReader([path]):
            pytest.skip("this rosbags version reads the bag itself")
    except AssertionError:
        pass

    def fail(*args, **kwargs):
        raise ros1_records.BagFormatError("walk disabled in this test")

    monkeypatch.setattr(rosbag, "read_unindexed", fail)
    with pytest.raises(ReaderError, match=r"laser_scan_matcher_demo\.bag: rosbags cannot read"):
        read_rosbag(path)


def test_real_bag_missing_topic_lists_the_topics():
    path = REAL_SCANS / "laser_scan_matcher_demo.bag"
    if not path.is_file():
        pytest.skip(f"{path} is not available")
    pytest.importorskip("rosbags")
    with pytest.raises(ReaderError, match=r"no topic '/base_scan'; topics present: /scan \("):
        read_rosbag(path, topic="/base_scan")


# ---------------------------------------------------------------------------------------------
# FLASER beam angles, no-return codes, old bags, options, pose consistency


@pytest.mark.parametrize(
    ("beams", "first_deg", "last_deg"),
    [
        (181, -90.0, 90.0),  # SICK LMS, 1 deg: the full 180 degrees
        (361, -90.0, 90.0),  # SICK LMS, 0.5 deg: the full 180 degrees
        (180, -90.0, 89.0),  # the same scanners with the last beam dropped
        (360, -90.0, 89.5),
        (401, -50.0, 50.0),  # SICK in its 100 deg mode, 0.25 deg
        (400, -50.0, 49.75),
        (91, -90.0, 90.0),  # outside CARMEN's table: 180 degrees evenly
    ],
)
def test_flaser_beam_angles_follow_the_scanner_geometry(tmp_path, beams, first_deg, last_deg):
    scans = read_carmen(write(tmp_path / "fan.log", flaser_line([1.0] * beams) + "\n"))
    degrees = np.degrees(scans.angles)
    assert degrees[0] == pytest.approx(first_deg, abs=1e-9)
    assert degrees[-1] == pytest.approx(last_deg, abs=1e-9)
    np.testing.assert_allclose(np.diff(degrees), (last_deg - first_deg) / (beams - 1), atol=1e-9)
    first, step = flaser_geometry(beams)
    np.testing.assert_allclose(scans.angles, first + step * np.arange(beams), rtol=0, atol=0)
    np.testing.assert_allclose(scans.lidar_config().beam_angles, scans.angles, atol=1e-9)


def clustered_log(rng: np.random.Generator, codes, longest: float) -> tuple[str, np.ndarray]:
    """A FLASER log of 300 scans of 181 beams: real returns spread over 0.5 m to ``longest``
    (cm resolution), and 10 % of the beams reading one of the no-return ``codes``."""
    ranges = np.round(rng.uniform(0.5, longest, size=(300, 181)), 2)
    missing = rng.random(ranges.shape) < 0.1
    ranges[missing] = rng.choice(codes, size=int(missing.sum()))
    text = "\n".join(flaser_line(row, stamp=i) for i, row in enumerate(ranges)) + "\n"
    return text, ranges


def test_a_cluster_of_no_return_codes_is_detected(tmp_path):
    rng = np.random.default_rng(5)
    # Killian's codes as a FLASER log states them, 51.05-51.16 m, and one rare long return
    # above them (51.16, read once) that the old rule "largest value" took as the only code.
    codes = np.array([51.05, 51.06, 51.06, 51.06, 51.07, 51.11, 51.12])
    text, ranges = clustered_log(rng, codes, longest=45.0)
    text += flaser_line([51.16] + [1.0] * 180, stamp=999) + "\n"
    scans = read_carmen(write(tmp_path / "codes.log", text))
    assert scans.max_range == 51.05
    np.testing.assert_array_equal(scans.ranges[:-1] == 0.0, np.isin(ranges, codes))
    np.testing.assert_array_equal(scans.ranges[:-1][ranges < 50], np.float32(ranges[ranges < 50]))
    assert scans.ranges[-1, 0] == 0.0
    # Millimetre codes of a scanner reaching 30 m.
    mm_codes = np.array([32.759, 32.761, 32.765])
    text, ranges = clustered_log(rng, mm_codes, longest=30.0)
    assert read_carmen(write(tmp_path / "mm.log", text)).max_range == 32.759
    # Stated explicitly, the threshold wins.
    assert read_carmen(tmp_path / "mm.log", max_range=30.0).max_range == 30.0


def test_a_log_without_no_return_codes_keeps_every_range(tmp_path):
    ranges = np.round(np.random.default_rng(2).uniform(0.5, 45.0, size=(200, 181)), 2)
    text = "\n".join(flaser_line(row, stamp=i) for i, row in enumerate(ranges)) + "\n"
    scans = read_carmen(write(tmp_path / "clean.log", text))
    assert no_return_threshold(ranges) is None
    assert scans.max_range == ranges.max() and scans.valid_fraction == 1.0
    np.testing.assert_array_equal(scans.ranges, np.float32(ranges))


@pytest.mark.parametrize("magic", [b"#ROSRECORD V1.2\n", b"#ROSLOG V1.1\n", b"#ROSRECORD V1.1\n"])
def test_old_bag_formats_are_refused_naming_the_version_and_the_conversion(tmp_path, magic):
    for name in ("old.bag", "old.dat"):  # by content as well as by suffix
        path = tmp_path / name
        path.write_bytes(magic + b"op=\x02" + b" " * 100)
        version = magic[1:-1].decode()
        with pytest.raises(
            ReaderError, match=rf"{name}: a ROS bag of format {version};.*rosbag fix"
        ):
            read_scans(path)


def test_read_scans_refuses_options_of_another_format(tmp_path):
    path = write(tmp_path / "run.log", CARMEN_LOG)
    with pytest.raises(ValueError, match=r"run\.log: is a CARMEN log; the option\(s\) topic"):
        read_scans(path, topic="/scan")
    graph = write(tmp_path / "graph.g2o", G2O_TEXT)
    with pytest.raises(ValueError, match=r"is a g2o graph; the option\(s\) max_range"):
        read_scans(graph, max_range=10.0)


def test_corrected_poses_pass_and_odometry_drift_is_detected_from_revisits(killian):
    good = pose_consistency(killian)
    assert good.revisits > 10 and not good.odometry_like
    assert good.misaligned_fraction < 0.15 and good.misalignment < 0.06
    odometry = RecordedScans(
        ranges=killian.ranges,
        angles=killian.angles,
        max_range=killian.max_range,
        poses=drifting(killian.poses, 0.5),
        source="odometry.g2o",
    )
    bad = pose_consistency(odometry)
    assert bad.odometry_like and bad.misaligned_fraction > 0.2
    with pytest.raises(ReaderError, match=r"odometry\.g2o: the poses look like raw odometry"):
        check_poses(odometry, action="raise", what="this test")
    with pytest.warns(PoseWarning, match="of the wall points lie over 0.2 m"):
        check_poses(odometry, action="warn", what="this test")
    single_pass = killian.subset(np.arange(20))  # no revisit: nothing to check
    assert pose_consistency(single_pass) == PoseConsistency(None, None, 0)
