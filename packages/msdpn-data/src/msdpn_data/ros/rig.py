"""A rig's rules as ROS gives it, one set for ``msdpn-data convert rosbag``, ``msdpn-bench
predict --bag`` and the ``msdpn-ros`` node.

- A rig file must match the frames: its camera the images' size, its laser the scans' beam count
  (:func:`check_rig_file`).
- Without one, K and the size come from CameraInfo, checked against the images; its distortion
  is not applied, only noted (:func:`camera_from_info`).
- The laser-to-camera transform comes from tf (a recording's ``/tf_static``, or the node's tf2);
  gravity (``ref-d`` extrudes along it) is the ``-z`` axis of the base frame where tf knows it,
  else the laser's own ``-z`` (:func:`gravity_from_base`); the laser is the scans' beam layout
  (:func:`rig_from_tf`).

Every check raises a one-line :class:`CalibrationError` naming the file or topic.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.calibration import LaserSpec, Rig
from msdpn_core.camera import PinholeCamera, size_text
from msdpn_core.errors import CalibrationError
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

from msdpn_data.ros.messages import decode_camera_info

#: Gravity of a level laser, in its frame (REP-103: z up).
DOWN = (0.0, 0.0, -1.0)


def check_camera_size(camera: PinholeCamera, image_size: tuple[int, int], where: object, images: str,
                      key: str | None = None) -> None:
    """The camera must be of the images' size.

    Args:
        camera: the calibrated camera.
        image_size: ``(H, W)`` of the images.
        where: the file or topic the camera comes from.
        images: what the images are, for the message (``"/camera/color/image_raw images"``).
        key: the key in ``where`` (``"camera"`` in a rig file).
    """
    if tuple(camera.size) != tuple(image_size):
        raise CalibrationError(where, f"camera is {size_text(camera.size)} but {images} are "
                               f"{size_text(image_size)} (HxW)", key=key)


def check_rig_file(rig: Rig, path: Path, image_size: tuple[int, int], scan_beams: int, images: str,
                   scans: str) -> None:
    """A rig file must match the frames: its camera the images' size, its laser the scans' beams.

    Args:
        rig: the rig read from ``path``.
        path: the rig file, named in the message.
        image_size: ``(H, W)`` of the images.
        scan_beams: the scans' beam count (0: a scan without beams, which says nothing).
        images: what the images are, for the message.
        scans: what the scans are, for the message (``"/scan scans"``).
    """
    check_camera_size(rig.camera, image_size, path, images, key="camera")
    if scan_beams and rig.laser.beams != scan_beams:
        raise CalibrationError(path, f"laser has {rig.laser.beams} beams but {scans} have {scan_beams}",
                               key="laser.beams")


def camera_from_info(msg: Any, topic: str, image_size: tuple[int, int], images: str,
                     where: str | None = None) -> tuple[PinholeCamera, dict[str, Any], str | None]:
    """The camera of a CameraInfo (K and the size), checked against the images.

    Args:
        msg: the ``sensor_msgs/CameraInfo`` (either ROS, either client).
        topic: its topic, for the note.
        image_size: ``(H, W)`` of the images.
        images: what the images are, for the message.
        where: what errors name (default ``topic``; a bag's ``"BAG [TOPIC]"``).

    Returns:
        The camera; its distortion ``{"model", "D"}``; a note when ``D`` is not all zero (it is
        not applied: msdpn works on undistorted images), else ``None``.
    """
    where = where or topic
    camera, dist, model = decode_camera_info(msg, where)
    check_camera_size(camera, image_size, where, images)
    note = None
    if np.any(np.abs(dist) > 1e-9):
        note = (f"{topic} has {model} distortion D = {np.array2string(dist, precision=4)}, not applied: "
                f"use rectified images (image_rect) if it is not negligible")
    return camera, {"model": model, "D": dist.tolist()}, note


def gravity_from_base(laser_from_base: RigidTransform | None) -> tuple[float, float, float]:
    """Gravity in the laser frame: the base frame's ``-z`` (a robot's base is level, REP-103),
    or the laser's own ``-z`` where tf does not know the base.

    Args:
        laser_from_base: ``T_laser_base`` (maps base-frame points into the laser frame), or ``None``.
    """
    if laser_from_base is None:
        return DOWN
    return tuple(float(x) for x in laser_from_base.apply_direction(np.array(DOWN)))  # type: ignore[return-value]


def optical_frame_note(laser_to_camera: RigidTransform, camera_frame: str) -> str | None:
    """A note when the laser's forward axis does not point roughly along the camera's ``z``: the
    camera frame is then likely not the optical one (``camera_link`` is x forward)."""
    forward = laser_to_camera.apply_direction(np.array([1.0, 0.0, 0.0]))
    if forward[2] >= 0.5:
        return None
    return (f"the laser's forward axis points along camera ({forward[0]:.2f}, {forward[1]:.2f}, "
            f"{forward[2]:.2f}): is {camera_frame!r} the optical frame (z forward)? check `msdpn-data info` "
            f"and `msdpn-data overlay`")


def rig_from_tf(camera: PinholeCamera, laser_to_camera: RigidTransform, gravity: Any, scan: LaserScan) -> Rig:
    """The rig ROS describes: CameraInfo's camera, tf's transform and gravity, and the scan's beam
    layout as its laser (ROS has no message for a laser's fixed geometry).

    Args:
        camera: from :func:`camera_from_info`.
        laser_to_camera: maps laser-frame points into the camera frame.
        gravity: ``(3,)`` down in the laser frame (:func:`gravity_from_base`).
        scan: a scan of the laser.
    """
    return Rig(camera, laser_to_camera, LaserSpec.from_scan(scan), np.asarray(gravity, dtype=np.float64))
