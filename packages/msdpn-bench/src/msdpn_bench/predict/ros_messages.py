"""A prediction as ROS messages: REP 118 depth, its CameraInfo, the preview, the inputs.

:func:`output_messages` gives a prediction's messages, each as its fields (but the header) in
plain Python and numpy values, with the source image's stamp and frame: the same for every ROS
client, ``rosbags``' types in ``predict --bag``'s files (:class:`RosTypes` builds and
serialises them with ``rosbags``' ROS 1 (Noetic) or ROS 2 (Humble) types, for a ``.bag`` or an
``.mcap`` file) and ``rospy``'s in the live node.

- depth: ``sensor_msgs/Image`` ``32FC1``, metres, NaN where there is no value (REP 118); at
  the input camera's size by default, aligned to its colour image as a RealSense's aligned
  depth is (:meth:`~msdpn_bench.predict.frames.DepthFrame.at`), or at the model's;
- camera info: ``sensor_msgs/CameraInfo`` of the depth image's camera (the input camera's K
  and size; at the model's size, K after crop and resize), no distortion, ``P = [K | 0]``;
- preview: ``sensor_msgs/CompressedImage``, JPEG, at the model's size.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import MsdpnError
from msdpn_core.scan import LaserScan
from msdpn_data.ros.messages import CAMERA_INFO, COMPRESSED_IMAGE, IMAGE, ros1_names, stamp_ns

from msdpn_bench.predict.frames import DepthFrame
from msdpn_bench.predict.outputs import preview

DEPTH_TOPIC = "/msdpn/depth"
CAMERA_INFO_TOPIC = "/msdpn/camera_info"
PREVIEW_TOPIC = "/msdpn/preview"
#: Where a store's frames (which have no topics of their own) write their inputs.
INPUT_IMAGE_TOPIC = "/msdpn/input/image"
INPUT_SCAN_TOPIC = "/msdpn/input/scan"
#: JPEG quality of the preview.
PREVIEW_QUALITY = 90


def depth_image_fields(depth: np.ndarray) -> dict[str, Any]:
    """``(H, W)`` metres -> an Image's fields: ``32FC1``, little-endian, NaN where the depth is
    not a positive finite number (REP 118's "no value")."""
    d = np.asarray(depth, dtype=np.float32)
    d = np.where(np.isfinite(d) & (d > 0), d, np.float32(np.nan)).astype("<f4")
    h, w = d.shape
    return {"height": h, "width": w, "encoding": "32FC1", "is_bigendian": 0, "step": w * 4,
            "data": np.ascontiguousarray(d).view(np.uint8).reshape(-1)}


def rgb_image_fields(rgb: np.ndarray) -> dict[str, Any]:
    """``(H, W, 3)`` uint8 RGB -> an Image's fields, ``rgb8``."""
    h, w = rgb.shape[:2]
    return {"height": h, "width": w, "encoding": "rgb8", "is_bigendian": 0, "step": w * 3,
            "data": np.ascontiguousarray(rgb, dtype=np.uint8).reshape(-1)}


def camera_info_fields(camera: PinholeCamera) -> dict[str, Any]:
    """A CameraInfo's fields for ``camera`` (ROS 2's lower-case ``d k r p``): no distortion, the
    identity rectification, ``P = [K | 0]``, no binning, the whole image as region of interest."""
    k = camera.K.astype(np.float64)
    return {"height": camera.height, "width": camera.width, "distortion_model": "plumb_bob",
            "d": np.zeros(5), "k": k.reshape(-1), "r": np.eye(3).reshape(-1),
            "p": np.c_[k, np.zeros(3)].reshape(-1), "binning_x": 0, "binning_y": 0}


def scan_fields(scan: LaserScan) -> dict[str, Any]:
    """A LaserScan's fields for ``scan`` (no intensities, no timing)."""
    n = len(scan)
    return {"angle_min": float(scan.angle_min), "angle_max": float(scan.angle_min + (n - 1) * scan.angle_increment),
            "angle_increment": float(scan.angle_increment), "time_increment": 0.0, "scan_time": 0.0,
            "range_min": float(scan.range_min), "range_max": float(scan.range_max),
            "ranges": np.asarray(scan.ranges, dtype=np.float32), "intensities": np.zeros(0, np.float32)}


def preview_fields(rgb: np.ndarray) -> dict[str, Any]:
    """``(H, W, 3)`` uint8 RGB -> a CompressedImage's fields: JPEG."""
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, PREVIEW_QUALITY])
    if not ok:
        raise MsdpnError("could not encode the preview as JPEG")
    return {"format": "jpeg", "data": buf.reshape(-1)}


@dataclass(frozen=True)
class OutputMessage:
    """One message of a prediction.

    Attributes:
        topic: where ``predict --bag`` writes it (:data:`DEPTH_TOPIC`, :data:`CAMERA_INFO_TOPIC`,
            :data:`PREVIEW_TOPIC`).
        msgtype: its type.
        stamp_ns: its header's stamp: the source image's, integer nanoseconds.
        frame_id: its header's frame: the source image's.
        fields: its fields but the header.
    """

    topic: str
    msgtype: str
    stamp_ns: int
    frame_id: str
    fields: dict[str, Any]


def output_messages(out: DepthFrame, scale: tuple[float, float] | None, *, with_preview: bool = True,
                    output_size: str = "camera") -> Iterator[OutputMessage]:
    """The depth, its CameraInfo and (``with_preview``) the preview of a prediction, in that
    order, each made when it is reached: a live node's depth goes out before the preview is drawn.

    Args:
        out: the prediction.
        scale: the preview's colour range, metres (``None``: the frame's own).
        with_preview: whether to give the preview too.
        output_size: the depth at the input camera's size (``"camera"``) or the model's.
    """
    stamp, frame_id = out.frame.nanoseconds, out.frame.frame_id
    depth, camera = out.at(output_size)
    yield OutputMessage(DEPTH_TOPIC, IMAGE, stamp, frame_id, depth_image_fields(depth))
    yield OutputMessage(CAMERA_INFO_TOPIC, CAMERA_INFO, stamp, frame_id, camera_info_fields(camera))
    if with_preview:
        picture = preview(out.rendered, out.depth, scale)  # type: ignore[arg-type]
        yield OutputMessage(PREVIEW_TOPIC, COMPRESSED_IMAGE, stamp, frame_id, preview_fields(picture))


class RosTypes:
    """``rosbags``' message types of ROS 1 (Noetic) or ROS 2 (Humble): builds, re-types and
    serialises the messages of a prediction."""

    def __init__(self, ros1: bool) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.ros1 = ros1
        self.store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        self.types = self.store.types

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        """A ``std_msgs/Header`` (ROS 1's ``seq`` is 0)."""
        t = self.types
        stamp = t["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        extra = {"seq": 0} if self.ros1 else {}
        return t["std_msgs/msg/Header"](**extra, stamp=stamp, frame_id=frame_id)

    def make(self, msgtype: str, header: Any, fields: dict[str, Any]) -> Any:
        """A message of ``msgtype`` from its header and fields (CameraInfo's ``d k r p`` are
        ROS 1's ``D K R P``; its region of interest is the whole image)."""
        t = self.types
        fields = dict(fields)
        if msgtype == CAMERA_INFO:
            fields["roi"] = t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                                 do_rectify=False)
            if self.ros1:
                fields = ros1_names(fields)
        return t[msgtype](header=header, **fields)

    def copy(self, msg: Any, msgtype: str) -> Any:
        """``msg`` (an Image, CompressedImage or LaserScan deserialised by ``rosbags`` from
        either ROS) as this ROS's message: the same fields and header stamp and frame."""
        names = [f.name for f in dataclasses.fields(self.types[msgtype]) if f.name != "header"]
        header = self.header(stamp_ns(msg), str(msg.header.frame_id))
        return self.make(msgtype, header, {n: getattr(msg, n) for n in names})

    def serialize(self, msg: Any, msgtype: str) -> bytes:
        """The message's bytes: ROS 1 serialisation, or ROS 2's CDR."""
        if self.ros1:
            return bytes(self.store.serialize_ros1(msg, msgtype))
        return bytes(self.store.serialize_cdr(msg, msgtype))
