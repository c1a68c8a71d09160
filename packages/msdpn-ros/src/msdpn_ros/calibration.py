"""Where the node's rig comes from: a rig file, or CameraInfo's K and the ``/tf_static`` tree.

Every frame is checked against the rig (:func:`check_frame`, by the rules ``convert rosbag``
checks a bag by, :mod:`msdpn_data.ros.rig`): an image of another size than the rig's camera, or
a scan of another beam count or angles than its laser, is a bad frame, skipped
(:class:`~msdpn_ros.health.Skipped`) with a line naming the file or topic. A scan with no beams
at all is a scan with no returns: predicted as the model predicts without laser points
(:func:`no_returns`). The tf path waits
(:class:`NotYet`) until a CameraInfo and the laser-to-camera transform have arrived. Gravity
(``ref-d`` extrudes along it) is the ``-z`` axis of the base frame where tf knows it, else the
laser's own ``-z``, as in ``convert rosbag``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.calibration import LaserSpec, Rig, read_rig
from msdpn_core.camera import size_text
from msdpn_core.errors import CalibrationError
from msdpn_core.scan import LaserScan
from msdpn_data.ros.messages import decode_transform, field
from msdpn_data.ros.rig import camera_from_info, check_camera_size, gravity_from_base, rig_from_tf

from msdpn_ros.health import Skipped

#: ``lookup(target_frame, source_frame)``: the latest ``geometry_msgs/TransformStamped`` mapping
#: source points into target (tf2's ``lookup_transform``), or ``None`` while tf lacks it.
Lookup = Callable[[str, str], Any]


class NotYet(Exception):  # noqa: N818 (not an error: the node waits and says for what)
    """The rig cannot be made yet; the message says what is awaited."""


def check_frame(rig: Rig, image_size: tuple[int, int], scan: LaserScan, where: object, image_topic: str,
                scan_topic: str, laser_from: str) -> None:
    """An image of the rig camera's size and a scan of its laser's beams (count, first and last
    angle within half a beam), else :class:`~msdpn_ros.health.Skipped` (``image size``,
    ``scan layout``).

    Args:
        rig: the rig.
        image_size: ``(H, W)`` of the image.
        scan: the paired scan.
        where: where the rig's camera comes from (the rig file, or the CameraInfo topic), for the line.
        image_topic: the image topic, for the line.
        scan_topic: the scan topic, for the line.
        laser_from: where the rig's laser comes from, for the line.
    """
    try:
        check_camera_size(rig.camera, image_size, where, f"{image_topic} images", key="camera")
    except CalibrationError as exc:
        raise Skipped("image size", image_topic, str(exc)) from None
    laser, half = rig.laser, abs(rig.laser.angle_increment) / 2
    ends = [laser.angle_min, laser.angle_min + (laser.beams - 1) * laser.angle_increment]
    got = [scan.angle_min, scan.angle_min + (len(scan) - 1) * scan.angle_increment]
    if len(scan) != laser.beams or any(abs(a - b) > half for a, b in zip(ends, got, strict=True)):
        raise Skipped("scan layout", scan_topic,
                      f"{len(scan)} beams from {np.degrees(got[0]):.2f} to {np.degrees(got[1]):.2f} deg, but the "
                      f"laser of {where} has {laser.beams} from {np.degrees(ends[0]):.2f} to "
                      f"{np.degrees(ends[1]):.2f} deg")


def no_returns(laser: LaserSpec) -> LaserScan:
    """A scan of ``laser``'s beams, none with a return: what a scan message without any beam
    gives the model (no laser points)."""
    return LaserScan(np.full(laser.beams, np.inf, np.float32), laser.angle_min, laser.angle_increment,
                     laser.range_min, laser.range_max)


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

    @property
    def laser(self) -> LaserSpec:
        """The rig's laser."""
        return self.rig.laser

    def rig_for(self, image_size: tuple[int, int], image_frame: str, scan: LaserScan, scan_frame: str) -> Rig:
        """The rig, checked against this image and scan (:func:`check_frame`).

        Args:
            image_size: ``(H, W)`` of the image.
            image_frame: the image's frame (unused: the file gives the transform).
            scan: the paired scan.
            scan_frame: the scan's frame (unused).
        """
        check_frame(self.rig, image_size, scan, self.path, self.image_topic, self.scan_topic,
                    f"the laser of {self.path}")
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
                 warn: Callable[[str], None], scan_topic: str = "scan") -> None:
        self.lookup = lookup
        self.base_frame = base_frame
        self.image_topic, self.camera_info_topic, self.scan_topic = image_topic, camera_info_topic, scan_topic
        self.laser: LaserSpec | None = None  # the first scan's beam layout, which later scans must have
        self.name = f"{camera_info_topic} + /tf_static"
        self.warn = warn
        self.camera_info: Any = None
        self._made: tuple[tuple[Any, ...], Rig] | None = None
        self._warned = False

    def rig_for(self, image_size: tuple[int, int], image_frame: str, scan: LaserScan, scan_frame: str) -> Rig:
        """The rig of this image and scan frame, checked against them (:func:`check_frame`);
        made again when a new CameraInfo arrived.

        Args:
            image_size: ``(H, W)`` of the image.
            image_frame: the image's ``frame_id`` (the optical frame).
            scan: the paired scan (the first one's beam layout becomes the rig's laser).
            scan_frame: the scan's ``frame_id``.
        """
        info = self.camera_info
        if info is None:
            raise NotYet(f"no CameraInfo on {self.camera_info_topic} yet (or give --rig)")
        if (int(info.height), int(info.width)) != tuple(image_size):
            raise Skipped("image size", self.image_topic, f"{self.camera_info_topic}: camera is "
                          f"{size_text((int(info.height), int(info.width)))} but {self.image_topic} images "
                          f"are {size_text(image_size)} (HxW)")
        if self.laser is None:
            self.laser = LaserSpec.from_scan(scan)
        camera_frame, laser_frame = image_frame.lstrip("/"), scan_frame.lstrip("/")
        # CameraInfo comes with every image: the rig is made again only when it says otherwise
        key = (tuple(field(info, "k")), tuple(field(info, "d")), int(info.width), int(info.height),
               camera_frame, laser_frame)
        if self._made is None or self._made[0] != key:
            self._made = (key, self._make(info, image_size, camera_frame, laser_frame))
        rig = self._made[1]
        check_frame(rig, image_size, scan, self.camera_info_topic, self.image_topic, self.scan_topic,
                    f"the first {self.scan_topic} scan")
        return rig

    def _make(self, info: Any, image_size: tuple[int, int], camera_frame: str, laser_frame: str) -> Rig:
        camera, _, note = camera_from_info(info, self.camera_info_topic, image_size, f"{self.image_topic} images")
        if note is not None and not self._warned:
            self._warned = True
            self.warn(note)
        stamped = self.lookup(camera_frame, laser_frame)
        if stamped is None:
            raise NotYet(f"no transform from {laser_frame!r} to {camera_frame!r} in /tf_static yet (or give --rig)")
        base = self.lookup(laser_frame, self.base_frame)
        gravity = gravity_from_base(None if base is None else decode_transform(base)[2])
        return rig_from_tf(camera, decode_transform(stamped)[2], gravity, no_returns(self.laser))
