"""Readers for recorded real 2D-lidar scans: CARMEN logs, g2o graphs with scans, ROS bags.

Every reader returns one :class:`RecordedScans`: ranges in metres with the project's
no-return convention (:data:`~lidar_nav_envs.sensor.INVALID_RANGE`, ``0.0``), beam angles in
the sensor frame, and, where the log has them, the sensor's world-frame poses and the scan
timestamps. A format of your own needs no reader here: build a :class:`RecordedScans` from
its arrays.

The modules, one format or idea each:

* :mod:`~lidar_nav_envs.readers.recording` -- :class:`RecordedScans`, :class:`ReaderError`,
  :class:`UnknownFormatError`, :class:`ReaderWarning`;
* :mod:`~lidar_nav_envs.readers.report` -- :class:`ReadReport`: what a reader passed over
  (lines that are not scans, by kind; raw values read as no return, by reason);
* :mod:`~lidar_nav_envs.readers.carmen` -- CARMEN logs (FLASER, ROBOTLASER1), with the
  FLASER beam-angle rule (:func:`flaser_geometry`);
* :mod:`~lidar_nav_envs.readers.no_return` -- the no-return rule of every reader, and finding
  a log's no-return codes (:func:`no_return_threshold`);
* :mod:`~lidar_nav_envs.readers.g2o` -- g2o graphs with ROBOTLASER1 scans, Killian Court;
* :mod:`~lidar_nav_envs.readers.rosbag` -- ROS1 and ROS2 bags through ``rosbags``;
* :mod:`~lidar_nav_envs.readers.ros1_records` -- ROS1 bags that ``rosbags`` rejects, read
  without their index;
* :mod:`~lidar_nav_envs.readers.poses` -- whether poses are consistent or raw odometry;
* :mod:`~lidar_nav_envs.readers.detect` -- :func:`read_scans`, any format by its content.

The no-return rule (:mod:`~lidar_nav_envs.readers.no_return`), for every format: a range is
:data:`INVALID_RANGE` if it is not a distance (not finite, not positive, beyond 1000 m, -- ROS
-- below ``range_min``), at or above the maximum range (stated, given, or -- CARMEN FLASER --
the lowest of the log's no-return codes, found from their counts; Killian stores no return as
50.01..51.2 m with a 50 m maximum; ROS: above ``range_max``), or on a dead beam (one far value
in every scan). :attr:`RecordedScans.report` counts the values of each reason.

Angles are in radians, counter-clockwise, 0 along the sensor's forward axis.

Malformed input raises :class:`ReaderError` naming the file and the 1-based line (or message)
number; with ``on_error="skip"`` such lines are skipped, counted in
:attr:`RecordedScans.skipped` (and by kind in :attr:`RecordedScans.report`) and reported in
one :class:`ReaderWarning`. Lines of other kinds (other messages, comments) are not read, only
counted by kind in the report. A file of no known format raises :class:`UnknownFormatError`,
whose message shows how to build a :class:`RecordedScans` from arrays instead.
"""

from lidar_nav_envs.readers.carmen import CARMEN_MESSAGES, flaser_geometry, read_carmen
from lidar_nav_envs.readers.detect import read_scans
from lidar_nav_envs.readers.g2o import KILLIAN_RESOURCE, load_killian, read_g2o
from lidar_nav_envs.readers.no_return import find_no_return, no_return_threshold
from lidar_nav_envs.readers.poses import (
    PoseConsistency,
    PoseWarning,
    check_poses,
    pose_consistency,
)
from lidar_nav_envs.readers.recording import (
    FROM_ARRAYS_EXAMPLE,
    OnError,
    ReaderError,
    ReaderWarning,
    RecordedScans,
    UnknownFormatError,
)
from lidar_nav_envs.readers.report import NoReturnValues, ReadReport, SkippedLines
from lidar_nav_envs.readers.rosbag import read_rosbag

__all__ = [
    "CARMEN_MESSAGES",
    "FROM_ARRAYS_EXAMPLE",
    "KILLIAN_RESOURCE",
    "NoReturnValues",
    "OnError",
    "PoseConsistency",
    "PoseWarning",
    "ReadReport",
    "ReaderError",
    "ReaderWarning",
    "RecordedScans",
    "SkippedLines",
    "UnknownFormatError",
    "check_poses",
    "find_no_return",
    "flaser_geometry",
    "load_killian",
    "no_return_threshold",
    "pose_consistency",
    "read_carmen",
    "read_g2o",
    "read_rosbag",
    "read_scans",
]
