"""rospy's messages in and out: decoding the inputs, the fields of what the node publishes.

Decoding goes through msdpn-data's decoders (:mod:`msdpn_data.converters.ros_messages`, the ones
``convert rosbag`` uses), so an image or scan means the same to the node as to a conversion.
rospy's (genpy's) messages differ from rosbags' in two ways handled here: ``uint8[]`` fields
are ``bytes``, and stamps are ``secs``/``nsecs``. The output fields follow REP 118 (depth as
``32FC1`` metres, NaN where there is no value). No ROS import: the node builds the messages.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_data.colour import colourise_depth, depth_range
from msdpn_data.converters import ros_messages as rm

#: The ROS 1 types each input topic may have.
IMAGE_TYPES = ("sensor_msgs/Image", "sensor_msgs/CompressedImage")
SCAN_TYPES = ("sensor_msgs/LaserScan",)
CAMERA_INFO_TYPES = ("sensor_msgs/CameraInfo",)
#: ``CompressedImage.format`` of ``~preview``.
PREVIEW_FORMAT = "jpeg"
PREVIEW_QUALITY = 90


def stamp_seconds(header: Any) -> float:
    """A ROS 1 header's stamp in seconds.

    Args:
        header: a ``std_msgs/Header`` (``stamp.secs``, ``stamp.nsecs``).
    """
    return int(header.stamp.secs) + int(header.stamp.nsecs) * 1e-9


def _with_array_data(msg: Any, fields: tuple[str, ...]) -> SimpleNamespace:
    """The message's ``fields``, with its ``bytes`` ``data`` as a uint8 array."""
    view = SimpleNamespace(**{f: getattr(msg, f) for f in fields})
    view.data = np.frombuffer(msg.data, dtype=np.uint8)
    return view


def decode_image(msg: Any, where: str) -> np.ndarray:
    """A ``sensor_msgs/Image`` or ``CompressedImage`` -> ``(H, W, 3)`` uint8 RGB.

    Args:
        msg: the message.
        where: what to name in an error (the topic).
    """
    fields = ("encoding", "height", "width", "step", "is_bigendian") if hasattr(msg, "encoding") else ("format",)
    return rm.decode_color(_with_array_data(msg, fields), where)


def depth_image_fields(depth: np.ndarray) -> dict[str, Any]:
    """The fields of a ``32FC1`` ``sensor_msgs/Image`` holding ``depth`` (REP 118).

    Args:
        depth: ``(H, W)`` metres; ``<= 0`` and non-finite values become NaN (no value).
    """
    d = np.asarray(depth, dtype=np.float32)
    d = np.where(np.isfinite(d) & (d > 0), d, np.float32(np.nan)).astype("<f4")
    h, w = d.shape
    return {"height": h, "width": w, "encoding": "32FC1", "is_bigendian": 0, "step": 4 * w,
            "data": d.tobytes()}


def camera_info_fields(camera: PinholeCamera) -> dict[str, Any]:
    """The fields of a ``sensor_msgs/CameraInfo`` for the predicted image's camera: its ``K``
    and size after crop and resize; no distortion (the image is the rectified one).

    Args:
        camera: the intrinsics of the predicted depth image.
    """
    k = np.asarray(camera.K, dtype=np.float64)
    p = np.concatenate([k, np.zeros((3, 1))], axis=1)
    return {"height": int(camera.height), "width": int(camera.width), "distortion_model": "plumb_bob",
            "D": [0.0] * 5, "K": [float(x) for x in k.reshape(-1)],
            "R": [float(x) for x in np.eye(3).reshape(-1)], "P": [float(x) for x in p.reshape(-1)]}


def preview_fields(depth: np.ndarray) -> dict[str, Any]:
    """The fields of a ``sensor_msgs/CompressedImage``: ``depth`` coloured on its own range
    (near red, far blue, no value black; :func:`~msdpn_data.colour.colourise_depth`) as JPEG.

    Args:
        depth: ``(H, W)`` metres.
    """
    lo, hi = depth_range(depth)
    ok, buf = cv2.imencode(".jpg", colourise_depth(depth, lo, hi)[:, :, ::-1],
                           [cv2.IMWRITE_JPEG_QUALITY, PREVIEW_QUALITY])
    if not ok:  # cv2 encodes any uint8 image; a failure is a bug, not bad input
        raise RuntimeError("cv2.imencode could not encode the preview")
    return {"format": PREVIEW_FORMAT, "data": buf.tobytes()}
