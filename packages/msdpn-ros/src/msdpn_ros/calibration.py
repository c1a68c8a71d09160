"""Where the node's rig comes from: a rig file, or CameraInfo's K and the ``/tf_static`` tree.

Both check what they are given against the frames that arrive, as ``convert rosbag`` checks a
bag: a camera of another size than the images, or a laser with another beam count than the
scans, is a one-line error naming the file or topic. The tf path waits (:class:`NotYet`) until
a CameraInfo and the laser-to-camera transform have arrived. Gravity (``ref-d`` extrudes along
it) is the ``-z`` axis of the base frame where tf knows it, else the laser's own ``-z``, as in
``convert rosbag``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from msdpn_core.calibration import LaserSpec, Rig, read_rig
from msdpn_core.errors import CalibrationError
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform
from msdpn_data.converters.ros_messages import decode_camera_info, decode_transforms

#: ``lookup(target_frame, source_frame)``: the latest ``geometry_msgs/TransformStamped`` mapping
#: source points into target (tf2's ``lookup_transform``), or ``None`` while tf lacks it.
Lookup = Callable[[str, str], Any]


class NotYet(Exception):  # noqa: N818 (not an error: the node waits and says for what)
    """The rig cannot be made yet; the message says what is awaited."""


def check_image_size(camera_size: tuple[int, int], image: tuple[int, int], where: object,
                     image_topic: str, key: str | None = None) -> None:
    """A camera of ``(width, height)`` ``camera_size`` must be that of the images.

    Args:
        camera_size: ``(width, height)`` of the calibrated camera.
        image: ``(width, height)`` of the images that arrive.
        where: the file or topic the camera comes from.
        image_topic: the image topic, for the message.
        key: the key in ``where`` (``"camera"`` in a rig file).
    """
    if tuple(camera_size) != tuple(image):
        raise CalibrationError(where, f"camera is {camera_size[1]}x{camera_size[0]} but {image_topic} "
                               f"images are {image[1]}x{image[0]} (HxW)", key=key)


class FileRig:
    """A rig file (docs/rig-file.md), read once.

    Args:
        path: the rig file.
        image_topic: the image topic, for messages.
        scan_topic: the scan topic, for messages.
    """

    def __init__(self, path: Path, image_topic: str, scan_topic: str) -> None:
        self.path = Path(path)
        self.rig = read_rig(self.path)
        self.image_topic, self.scan_topic = image_topic, scan_topic
        self.name = str(self.path)
        self._checked = False

    def rig_for(self, image_size: tuple[int, int], image_frame: str, scan: LaserScan, scan_frame: str) -> Rig:
        """The rig, once checked against the first image and scan.

        Args:
            image_size: ``(width, height)`` of the image.
            image_frame: the image's frame (unused: the file gives the transform).
            scan: the paired scan.
            scan_frame: the scan's frame (unused).
        """
        if not self._checked:
            cam = self.rig.camera
            check_image_size((cam.width, cam.height), image_size, self.path, self.image_topic, key="camera")
            if self.rig.laser.beams != len(scan):
                raise CalibrationError(self.path, f"laser has {self.rig.laser.beams} beams but {self.scan_topic} "
                                       f"scans have {len(scan)}", key="laser.beams")
            self._checked = True
        return self.rig


class TfRig:
    """K from the latest CameraInfo, the laser-to-camera transform and gravity from tf.

    Args:
        lookup: tf's latest transforms (see :data:`Lookup`).
        base_frame: the frame whose ``-z`` is down, if tf has it.
        image_topic: the image topic, for messages.
        camera_info_topic: the CameraInfo topic, for messages.
        warn: called once with a note (a CameraInfo with distortion).
    """

    def __init__(self, lookup: Lookup, base_frame: str, image_topic: str, camera_info_topic: str,
                 warn: Callable[[str], None]) -> None:
        self.lookup = lookup
        self.base_frame = base_frame
        self.image_topic, self.camera_info_topic = image_topic, camera_info_topic
        self.name = f"{camera_info_topic} + /tf_static"
        self.warn = warn
        self.camera_info: Any = None
        self._made: tuple[tuple[Any, ...], Rig] | None = None
        self._warned = False

    def rig_for(self, image_size: tuple[int, int], image_frame: str, scan: LaserScan, scan_frame: str) -> Rig:
        """The rig of this image and scan frame; made again when a new CameraInfo arrived.

        Args:
            image_size: ``(width, height)`` of the image.
            image_frame: the image's ``frame_id`` (the optical frame).
            scan: the paired scan (its beam geometry becomes the rig's laser).
            scan_frame: the scan's ``frame_id``.
        """
        info = self.camera_info
        if info is None:
            raise NotYet(f"no CameraInfo on {self.camera_info_topic} yet (or give --rig)")
        camera_frame, laser_frame = image_frame.lstrip("/"), scan_frame.lstrip("/")
        # CameraInfo comes with every image: the rig is made again only when it says otherwise
        key = (tuple(info.K), tuple(info.D), int(info.width), int(info.height), camera_frame, laser_frame)
        if self._made is not None and self._made[0] == key:
            return self._made[1]
        camera, dist, model = decode_camera_info(info, self.camera_info_topic)
        check_image_size((camera.width, camera.height), image_size, self.camera_info_topic, self.image_topic)
        if np.any(np.abs(dist) > 1e-9) and not self._warned:
            self._warned = True
            self.warn(f"{self.camera_info_topic} has {model} distortion D = {np.array2string(dist, precision=4)}, "
                      "not applied: subscribe to the rectified image (image_rect) if it is not negligible")
        stamped = self.lookup(camera_frame, laser_frame)
        if stamped is None:
            raise NotYet(f"no transform from {laser_frame!r} to {camera_frame!r} in /tf_static yet (or give --rig)")
        gravity = np.array([0.0, 0.0, -1.0])
        base = self.lookup(laser_frame, self.base_frame)
        if base is not None:
            gravity = _rigid(base).apply_direction(gravity)
        rig = Rig(camera, _rigid(stamped), LaserSpec.from_scan(scan), gravity)
        self._made = (key, rig)
        return rig


def _rigid(stamped: Any) -> RigidTransform:
    """``T_target_source`` of a TransformStamped that tf2 looked up (target: its header's frame)."""
    return decode_transforms(SimpleNamespace(transforms=[stamped]))[0][2]
