"""NCLT (University of Michigan North Campus) camera calibration and fixed body transforms.

Files, from the dataset's ``cam_params`` folder:

- ``K_camN.csv``: the 3x3 intrinsics of Ladybug3 camera ``N`` for the *undistorted, unrotated*
  image (1616 x 1232, as the sensor delivers it; the dataset's viewer rotates it by 90 degrees
  for display, which is the converter's business, not this module's).
- ``x_lb3_cN.csv``: the pose of camera ``N`` in the Ladybug3 head frame, as an "ssc" 6-vector
  ``[x, y, z, roll, pitch, yaw]`` (metres, degrees). As a transform it maps camera points into
  the lb3 frame (``camera_to_lb3``).

The fixed body transforms are the dataset paper's sensor poses (the Ladybug3 and Velodyne ones
are also the devkit's constants): each the ssc pose of a sensor in the body frame, i.e.
``sensor_to_body``. The body frame is NCLT's: x forward, y right, z down.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from msdpn_core.calibration._text import geometry, read_csv_matrix
from msdpn_core.camera import PinholeCamera
from msdpn_core.transform import RigidTransform

# ssc poses [x, y, z, roll, pitch, yaw] (metres, degrees) of the sensors in the body frame:
# the NCLT paper's sensor table (Carlevaris-Bianco et al., IJRR 2016, Table 4, "x_body,sensor").
# The Ladybug3 and Velodyne values are also the devkit's constants (project_vel_to_cam.py).
#: Ladybug3 head (devkit ``x_body_lb3``).
X_BODY_LB3 = (0.035, 0.002, -1.23, -179.93, -0.23, 0.50)
#: Velodyne HDL-32E (devkit ``x_body_vel``).
X_BODY_VELODYNE = (0.002, -0.004, -0.957, 0.807, 0.166, -90.703)
#: Hokuyo UTM-30LX (``hokuyo_30m``): rolled 180 degrees, so its frame is x forward, y left, z up.
X_BODY_HOKUYO_30M = (0.28, 0.0, -0.44, 180.0, 0.0, 0.0)
#: Hokuyo URG-04LX (``hokuyo_4m``): rolled 180 degrees and pitched 40 degrees towards the ground.
X_BODY_HOKUYO_4M = (0.31, 0.0, -0.38, 180.0, -40.0, 0.0)

#: lb3 head -> body.
LB3_TO_BODY = RigidTransform.from_ssc(X_BODY_LB3)
#: Velodyne -> body.
VELODYNE_TO_BODY = RigidTransform.from_ssc(X_BODY_VELODYNE)
#: Hokuyo UTM-30LX -> body.
HOKUYO_30M_TO_BODY = RigidTransform.from_ssc(X_BODY_HOKUYO_30M)
#: Hokuyo URG-04LX -> body.
HOKUYO_4M_TO_BODY = RigidTransform.from_ssc(X_BODY_HOKUYO_4M)

#: Size of a Ladybug3 image as recorded (width, height), before any rotation.
LB3_IMAGE_SIZE = (1616, 1232)


@dataclass(frozen=True, eq=False)
class NcltCameraCalibration:
    """One Ladybug3 camera: intrinsics and its pose in the lb3 head.

    Attributes:
        k_path, x_lb3_c_path: the files read.
        K: ``(3, 3)`` float64 intrinsics (pixels) of the undistorted, unrotated image.
        camera_to_lb3: the ``x_lb3_cN`` pose, mapping camera points into the lb3 frame.
    """

    k_path: Path
    x_lb3_c_path: Path
    K: np.ndarray  # noqa: N815 - the paper's name
    camera_to_lb3: RigidTransform

    def camera(
        self, width: int = LB3_IMAGE_SIZE[0], height: int = LB3_IMAGE_SIZE[1]
    ) -> PinholeCamera:
        """Intrinsics for the unrotated undistorted image (default 1616 x 1232)."""
        return PinholeCamera.from_matrix(self.K, width, height)

    @property
    def body_to_camera(self) -> RigidTransform:
        """Body frame -> this camera: ``(lb3_to_body · camera_to_lb3)^-1``."""
        return (LB3_TO_BODY @ self.camera_to_lb3).inverse()

    def sensor_to_camera(self, sensor_to_body: RigidTransform) -> RigidTransform:
        """A sensor on the body (given as sensor -> body) into this camera's frame."""
        return self.body_to_camera @ sensor_to_body

    @property
    def velodyne_to_camera(self) -> RigidTransform:
        """Velodyne frame -> this camera, for points in the Velodyne's own frame.

        The devkit's ``project_vel_to_cam.py`` treats ``velodyne_sync`` points as body-frame
        points and applies :attr:`body_to_camera` to them instead.
        """
        return self.sensor_to_camera(VELODYNE_TO_BODY)


def read_nclt_camera_calibration(
    k_path: str | Path, x_lb3_c_path: str | Path
) -> NcltCameraCalibration:
    """Read ``K_camN.csv`` (3x3, comma-separated) and ``x_lb3_cN.csv`` (6 numbers)."""
    k_path, x_path = Path(k_path), Path(x_lb3_c_path)
    k = read_csv_matrix(k_path, 3, 3)
    geometry(k_path, "K", lambda: PinholeCamera.from_matrix(k, 1, 1))
    ssc = read_csv_matrix(x_path, 1, 6)[0]
    pose = geometry(x_path, "x_lb3_c", lambda: RigidTransform.from_ssc(ssc))
    return NcltCameraCalibration(k_path, x_path, k, pose)
