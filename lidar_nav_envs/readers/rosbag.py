"""ROS bags (ROS1 ``.bag`` format 2.0, ROS2 bag folders) through ``rosbags``.

``sensor_msgs/LaserScan`` on one topic: beam ``i`` at ``angle_min + i * angle_increment`` (a
clockwise scan, ``angle_increment < 0``, is put into counter-clockwise order), the header stamp
as the time, ``range_max`` as the maximum range, no poses; ranges outside ``[range_min,
range_max]`` or not finite are no return. A ROS1 bag that ``rosbags`` rejects is read without
its index (:mod:`lidar_nav_envs.readers.ros1_records`). Bags of the formats before 2.0
(``#ROSRECORD V1.2``, ``#ROSLOG``, written by ROS before 2010) are refused, saying how to
convert them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs.readers._files import head
from lidar_nav_envs.readers._scans import LineError, Scan, ScanBuilder, check_on_error, describe
from lidar_nav_envs.readers.recording import OnError, PathLike, ReaderError, RecordedScans
from lidar_nav_envs.readers.ros1_records import ROS1_MAGIC, BagFormatError, read_unindexed

LASER_SCAN = "sensor_msgs/msg/LaserScan"
OLD_BAG_MAGICS = (b"#ROSRECORD V", b"#ROSLOG V", b"#ROSBAG V")
"""How ROS1 bags of every format version start (only ``#ROSBAG V2.0`` is read)."""
MALFORMED = "malformed LaserScan messages"


def read_rosbag(
    path: PathLike, topic: str = "/scan", *, on_error: OnError = "raise"
) -> RecordedScans:
    """Read ``sensor_msgs/LaserScan`` messages of one topic from a ROS1 or ROS2 bag.

    Args:
        path: a ROS1 ``.bag`` file (format 2.0) or a ROS2 bag folder (``metadata.yaml`` +
            storage files).
        topic: the LaserScan topic (the error for a missing one lists the topics present).
        on_error: ``"raise"`` (default) or ``"skip"`` messages that cannot be decoded or have
            no usable geometry (no beams, a zero or non-finite increment, ``range_max <= 0``).

    Beam angles come from ``angle_min`` and ``angle_increment`` (float32 in the message),
    ``max_range`` from ``range_max``; ranges outside ``[range_min, range_max]`` or not finite
    are :data:`~lidar_nav_envs.sensor.INVALID_RANGE`. Timestamps are the header stamps
    (seconds); there are no poses. Bags of an older format, bags neither ``rosbags`` nor the
    index-free walk can read, a topic of another type, and messages of different geometry
    raise :class:`~lidar_nav_envs.readers.ReaderError`.
    """
    path = Path(path)
    check_on_error(on_error)
    if not path.exists():
        raise FileNotFoundError(f"no such ROS bag: {path}")
    if path.is_file():
        _check_version(path)
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as error:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            "reading ROS bags needs the rosbags package: pip install 'lidar-nav-envs[real]'"
        ) from error
    builder = ScanBuilder(path, on_error, unit="message")
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.LATEST)) as reader:
            _check_topic(path, topic, {conn.topic: conn.msgtype for conn in reader.connections})
            connections = [conn for conn in reader.connections if conn.topic == topic]
            parser = _laser_scan_parser(reader.deserialize)
            for number, (conn, _, raw) in enumerate(reader.messages(connections), start=1):
                builder.parse(number, (raw, conn.msgtype), parser, kind=MALFORMED)
    except ReaderError:
        raise
    except Exception as error:  # rosbags raises assorted errors (even AssertionError)
        if not (path.is_file() and head(path, len(ROS1_MAGIC)) == ROS1_MAGIC):
            raise ReaderError(
                f"{path}: rosbags cannot read this bag ({describe(error)})"
            ) from error
        builder = ScanBuilder(path, on_error, unit="message")
        try:
            _read_without_index(path, topic, builder)
        except BagFormatError as fallback_error:
            raise ReaderError(
                f"{path}: rosbags cannot read this ROS1 bag ({describe(error)}) "
                f"and reading its chunks without the index failed too: {fallback_error}"
            ) from error
    return builder.finish(None, what=f"LaserScan messages on {topic}")


def _check_version(path: Path) -> None:
    """Refuse ROS1 bags of a format before 2.0, naming the version and the conversion."""
    first = head(path, 64).split(b"\n", 1)[0]
    if first + b"\n" == ROS1_MAGIC or not first.startswith(OLD_BAG_MAGICS):
        return
    version = first.decode("ascii", "replace").lstrip("#")
    raise ReaderError(
        f"{path}: a ROS bag of format {version}; only format 2.0 (ROS1 since 2010) and ROS2 "
        "bags are read. Convert it with ROS1's rosbag, which reads the old formats and writes "
        "2.0: `rosbag fix OLD.bag NEW.bag` (or `rosbag reindex` for a 2.0 bag without index)"
    )


def _read_without_index(path: Path, topic: str, builder: ScanBuilder) -> None:
    """Parse the ``topic`` messages of a ROS1 bag walked without its index."""
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC)
    laser_md5 = typestore.generate_msgdef(LASER_SCAN)[1]
    connections, messages = read_unindexed(path)
    _check_topic(path, topic, {conn.topic: conn.msgtype for conn in connections.values()})
    wanted = {number for number, conn in connections.items() if conn.topic == topic}
    for number in wanted:
        if connections[number].md5sum != laser_md5:
            raise ReaderError(
                f"{path}: topic {topic!r} has a LaserScan definition with md5 "
                f"{connections[number].md5sum}, not the standard {laser_md5}"
            )
    parser = _laser_scan_parser(typestore.deserialize_ros1)
    count = 0
    for number, raw in messages:
        if number in wanted:
            count += 1
            builder.parse(count, (raw, LASER_SCAN), parser, kind=MALFORMED)


def _laser_scan_parser(deserialize: Callable[[bytes, str], Any]) -> Callable[[Any], Scan]:
    def parse(item: tuple[bytes, str]) -> Scan:
        raw, msgtype = item
        try:
            msg = deserialize(raw, msgtype)
            ranges = np.asarray(msg.ranges, dtype=np.float64).reshape(-1)
            angle_min = float(msg.angle_min)
            increment = float(msg.angle_increment)
            range_min, range_max = float(msg.range_min), float(msg.range_max)
            stamp = float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)
        except Exception as error:  # a message that does not decode
            raise LineError(f"cannot decode ({describe(error)})") from None
        if ranges.size == 0:
            raise LineError("LaserScan has no ranges")
        if not (math.isfinite(angle_min) and math.isfinite(increment) and increment != 0.0):
            raise LineError(f"bad beam geometry: angle_min={angle_min}, increment={increment}")
        if not (math.isfinite(range_max) and range_max > 0.0 and math.isfinite(range_min)):
            raise LineError(f"bad range limits: [{range_min}, {range_max}]")
        if increment < 0.0:  # clockwise: reverse into counter-clockwise order
            angle_min += increment * (ranges.size - 1)
            increment = -increment
            ranges = ranges[::-1]
        return Scan(ranges, angle_min, increment, range_max, None, stamp, range_min, True)

    return parse


def _check_topic(path: Path, topic: str, found: Mapping[str, str]) -> str:
    if topic not in found:
        listing = ", ".join(f"{name} ({kind})" for name, kind in sorted(found.items()))
        raise ReaderError(f"{path}: no topic {topic!r}; topics present: {listing or 'none'}")
    msgtype = found[topic]
    if msgtype.replace("/msg/", "/") != "sensor_msgs/LaserScan":
        raise ReaderError(f"{path}: topic {topic!r} has type {msgtype}, not sensor_msgs/LaserScan")
    return msgtype
