"""Readers for recorded real 2D-lidar scans: CARMEN logs, g2o graphs with scans, ROS bags.

Every reader returns one :class:`RecordedScans`: ranges in metres with the project's
no-return convention (:data:`~lidar_nav_envs.sensor.INVALID_RANGE`, ``0.0``), beam angles in
the sensor frame, and, where the log has them, the sensor's world-frame poses and the scan
timestamps. A format of your own needs no reader here: build a :class:`RecordedScans` from
its arrays.

The modules, one format or idea each:

* :mod:`~lidar_nav_envs.readers.recording` -- :class:`RecordedScans`, :class:`ReaderError`,
  :class:`ReaderWarning`;
* :mod:`~lidar_nav_envs.readers.carmen` -- CARMEN logs (FLASER, ROBOTLASER1), with the
  FLASER beam-angle rule (:func:`flaser_geometry`);
* :mod:`~lidar_nav_envs.readers.no_return` -- finding a log's no-return codes
  (:func:`no_return_threshold`);
* :mod:`~lidar_nav_envs.readers.g2o` -- g2o graphs with ROBOTLASER1 scans, Killian Court;
* :mod:`~lidar_nav_envs.readers.rosbag` -- ROS1 and ROS2 bags through ``rosbags``;
* :mod:`~lidar_nav_envs.readers.ros1_records` -- ROS1 bags that ``rosbags`` rejects, read
  without their index;
* :mod:`~lidar_nav_envs.readers.poses` -- whether poses are consistent or raw odometry;
* :mod:`~lidar_nav_envs.readers.detect` -- :func:`read_scans`, any format by its content.

The no-return rule, per format: a range is :data:`INVALID_RANGE` if it is not finite, not
positive, or -- CARMEN and g2o -- at or above the maximum range (stated, given, or the
detected no-return code; Killian stores no return as 50.01..51.2 m with a 50 m maximum) or
-- ROS -- outside ``[range_min, range_max]``.

Angles are in radians, counter-clockwise, 0 along the sensor's forward axis.

Malformed input raises :class:`ReaderError` naming the file and the 1-based line (or message)
number; with ``on_error="skip"`` such lines are skipped, counted in
:attr:`RecordedScans.skipped` and reported in one :class:`ReaderWarning`.
"""

from lidar_nav_envs.readers.carmen import CARMEN_MESSAGES, flaser_geometry, read_carmen
from lidar_nav_envs.readers.detect import read_scans
from lidar_nav_envs.readers.g2o import KILLIAN_RESOURCE, load_killian, read_g2o
from lidar_nav_envs.readers.no_return import no_return_threshold
from lidar_nav_envs.readers.poses import (
    PoseConsistency,
    PoseWarning,
    check_poses,
    pose_consistency,
)
from lidar_nav_envs.readers.recording import (
    OnError,
    ReaderError,
    ReaderWarning,
    RecordedScans,
)
from lidar_nav_envs.readers.rosbag import read_rosbag

__all__ = [
    "CARMEN_MESSAGES",
    "KILLIAN_RESOURCE",
    "OnError",
    "PoseConsistency",
    "PoseWarning",
    "ReaderError",
    "ReaderWarning",
    "RecordedScans",
    "check_poses",
    "flaser_geometry",
    "load_killian",
    "no_return_threshold",
    "pose_consistency",
    "read_carmen",
    "read_g2o",
    "read_rosbag",
    "read_scans",
]
