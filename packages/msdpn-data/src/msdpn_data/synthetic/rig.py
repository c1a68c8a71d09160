"""The synthetic rig: a RealSense-like colour camera above a UST-20LX-like 2D laser.

The laser is level (the stored gravity is the laser's ``-z``) and ``LASER_BELOW_CAMERA`` below
the camera. The camera looks down by a small pitch relative to the laser; that pitch varies per
sequence (a re-seated mount), which is what spreads the scan's image rows the way the paper
reports for its own rig (Sec. III: minimum row 101.2 +/- 8.8 px at 304x228). See
docs/datasets/synthetic.md for the geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform, rotation_from_rpy

#: The colour camera at its native resolution (RealSense D435i-like colour intrinsics).
NATIVE_CAMERA = PinholeCamera(fx=615.4, fy=615.6, cx=321.2, cy=238.9, width=640, height=480)

#: UST-20LX-like laser: 270 deg field of view in 0.25 deg steps (1081 beams), 20 m range.
LASER_BEAMS = 1081
LASER_ANGLE_MIN = float(np.deg2rad(-135.0))
LASER_INCREMENT = float(np.deg2rad(0.25))
LASER_RANGE_MIN = 0.02
LASER_RANGE_MAX = 20.0
#: Default range noise (1 sigma), metres; the UST-20LX is specified at +/-40 mm.
LASER_NOISE = 0.02

#: Height of the camera centre above the laser's scan plane, metres (nominal).
LASER_BELOW_CAMERA = 0.05
#: Camera pitch below the laser plane per sequence: mean and spread, degrees.
CAMERA_PITCH_DEG = (2.6, 1.7)
#: Small per-sequence mount misalignment (roll and yaw), 1 sigma, degrees.
CAMERA_ROLL_YAW_DEG = 0.7

GRAVITY = (0.0, 0.0, -1.0)


def laser_angles() -> np.ndarray:
    """``(1081,)`` beam angles in the laser frame, radians."""
    return LASER_ANGLE_MIN + np.arange(LASER_BEAMS) * LASER_INCREMENT


@dataclass(frozen=True, eq=False)
class SequenceRig:
    """The rig as mounted for one sequence.

    Attributes:
        camera: intrinsics at the stored image size.
        laser_to_camera: maps laser-frame points into the camera frame.
        laser_height: height of the laser above the floor, metres.
    """

    camera: PinholeCamera
    laser_to_camera: RigidTransform
    laser_height: float


def sample_rig(rng: np.random.Generator, width: int, height: int, *,
               laser_height: tuple[float, float] = (0.35, 0.8)) -> SequenceRig:
    """Draw one sequence's mount: camera pitch, small roll/yaw, camera offset, laser height."""
    pitch = np.deg2rad(rng.normal(*CAMERA_PITCH_DEG))
    roll, yaw = np.deg2rad(rng.normal(0.0, CAMERA_ROLL_YAW_DEG, 2))
    # Camera axes in the laser frame (x right = laser -y, y down = laser -z, z forward = laser
    # +x), then pitched down about the laser's y axis.
    base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    cam_to_laser_r = rotation_from_rpy(roll, pitch, yaw) @ base
    offset = np.array([rng.uniform(0.0, 0.04), rng.uniform(-0.02, 0.02),
                       LASER_BELOW_CAMERA + rng.uniform(-0.01, 0.01)])
    camera_to_laser = RigidTransform(cam_to_laser_r, offset)
    return SequenceRig(
        camera=NATIVE_CAMERA.resize(width, height),
        laser_to_camera=camera_to_laser.inverse(),
        laser_height=float(rng.uniform(*laser_height)),
    )


def laser_scan(ranges: np.ndarray, rng: np.random.Generator, noise: float) -> LaserScan:
    """A UST-20LX-like scan from exact ranges.

    Args:
        ranges: ``(1081,)`` exact ranges, metres (``inf`` = nothing hit).
        rng: the frame's noise generator.
        noise: range noise (1 sigma), metres.

    Returns:
        The scan with Gaussian range noise; beyond ``LASER_RANGE_MAX`` reads ``inf`` (REP-117's
        "no return within range").
    """
    r = np.asarray(ranges, dtype=np.float64)
    noisy = r + rng.normal(0.0, noise, r.shape) if noise > 0 else r
    noisy = np.where(np.isfinite(r) & (r < LASER_RANGE_MAX), np.maximum(noisy, LASER_RANGE_MIN), np.inf)
    return LaserScan(noisy.astype(np.float32), LASER_ANGLE_MIN, LASER_INCREMENT,
                     LASER_RANGE_MIN, LASER_RANGE_MAX)
