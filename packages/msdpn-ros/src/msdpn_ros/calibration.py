"""Where the node's rig comes from: a rig file, or CameraInfo's K and the ``/tf_static`` tree.

Both are checked against the frames that arrive by the rules ``convert rosbag`` checks a bag by
(:mod:`msdpn_data.ros.rig`): a camera of another size than the images, or a laser with another
beam count than the scans, is a one-line error naming the file or topic. The tf path waits
(:class:`NotYet`) until a CameraInfo and the laser-to-camera transform have arrived. Gravity
(``ref-d`` extrudes along it) is the ``-z`` axis of the base frame where tf knows it, else the
laser's own ``-z``, as in ``convert rosbag``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from msdpn_core.calibration import Rig, read_rig
from msdpn_core.scan import LaserScan
from msdpn_data.ros.messages import decode_transform, field
from msdpn_data.ros.rig import camera_from_info, check_rig_file, gravity_from_base, rig_from_tf

#: ``lookup(target_frame, source_frame)``: the latest ``geometry_msgs/TransformStamped`` mapping
#: source points into target (tf2's ``lookup_transform``), or ``None`` while tf lacks it.
Lookup = Callable[[str, str], Any]


class NotYet(Exception):  # noqa: N818 (not an error: the node waits and says for what)
    """The rig cannot be made yet; the message says what is awaited."""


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
            image_size: ``(H, W)`` of the image.
            image_frame: the image's frame (unused: the file gives the transform).
            scan: the paired scan.
            scan_frame: the scan's frame (unused).
        """
        if not self._checked:
            check_rig_file(self.rig, self.path, image_size, len(scan), f"{self.image_topic} images",
                           f"{self.scan_topic} scans")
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
            image_size: ``(H, W)`` of the image.
            image_frame: the image's ``frame_id`` (the optical frame).
            scan: the paired scan (its beam geometry becomes the rig's laser).
            scan_frame: the scan's ``frame_id``.
        """
        info = self.camera_info
        if info is None:
            raise NotYet(f"no CameraInfo on {self.camera_info_topic} yet (or give --rig)")
        camera_frame, laser_frame = image_frame.lstrip("/"), scan_frame.lstrip("/")
        # CameraInfo comes with every image: the rig is made again only when it says otherwise
        key = (tuple(field(info, "k")), tuple(field(info, "d")), int(info.width), int(info.height),
               camera_frame, laser_frame)
        if self._made is not None and self._made[0] == key:
            return self._made[1]
        camera, _, note = camera_from_info(info, self.camera_info_topic, image_size, f"{self.image_topic} images")
        if note is not None and not self._warned:
            self._warned = True
            self.warn(note)
        stamped = self.lookup(camera_frame, laser_frame)
        if stamped is None:
            raise NotYet(f"no transform from {laser_frame!r} to {camera_frame!r} in /tf_static yet (or give --rig)")
        base = self.lookup(laser_frame, self.base_frame)
        gravity = gravity_from_base(None if base is None else decode_transform(base)[2])
        rig = rig_from_tf(camera, decode_transform(stamped)[2], gravity, scan)
        self._made = (key, rig)
        return rig
