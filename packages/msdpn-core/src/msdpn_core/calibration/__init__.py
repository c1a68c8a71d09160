"""Calibration readers and the msdpn rig file.

Every reader raises :class:`msdpn_core.errors.CalibrationError` for a missing, malformed,
incomplete or inconsistent file, naming the file, the key or line, and what was expected.
"""

from msdpn_core.calibration.kitti import (
    KittiOdometryCalibration,
    KittiRawCalibration,
    read_kitti_odometry_calibration,
    read_kitti_raw_calibration,
)
from msdpn_core.calibration.nclt import (
    HOKUYO_4M_TO_BODY,
    HOKUYO_30M_TO_BODY,
    LB3_IMAGE_SIZE,
    LB3_TO_BODY,
    VELODYNE_TO_BODY,
    X_BODY_HOKUYO_4M,
    X_BODY_HOKUYO_30M,
    X_BODY_LB3,
    X_BODY_VELODYNE,
    NcltCameraCalibration,
    read_nclt_camera_calibration,
)
from msdpn_core.calibration.rig import LaserSpec, Rig, read_rig, rig_to_dict, write_rig
from msdpn_core.calibration.ros import read_camera_info_yaml

__all__ = [
    "HOKUYO_30M_TO_BODY",
    "HOKUYO_4M_TO_BODY",
    "LB3_IMAGE_SIZE",
    "LB3_TO_BODY",
    "VELODYNE_TO_BODY",
    "X_BODY_HOKUYO_30M",
    "X_BODY_HOKUYO_4M",
    "X_BODY_LB3",
    "X_BODY_VELODYNE",
    "KittiOdometryCalibration",
    "KittiRawCalibration",
    "LaserSpec",
    "NcltCameraCalibration",
    "Rig",
    "read_camera_info_yaml",
    "read_kitti_odometry_calibration",
    "read_kitti_raw_calibration",
    "read_nclt_camera_calibration",
    "read_rig",
    "rig_to_dict",
    "write_rig",
]
