"""rospy's messages in and out, as ``convert rosbag`` reads them and ``predict --bag`` writes them.

Decoding goes through msdpn-data's decoders (:mod:`msdpn_data.converters.ros_messages`, the ones
``convert rosbag`` uses), so an image or scan means the same to the node as to a conversion.
The outputs' fields are :mod:`msdpn_bench.predict.ros_messages`'s, the ones ``predict --bag`` writes into
an MCAP or a bag (REP 118 depth, its CameraInfo, the preview). rospy's (genpy's) messages differ
from rosbags' in three ways handled here: ``uint8[]`` fields are ``bytes``, stamps are
``secs``/``nsecs`` and CameraInfo's matrices are ``D K R P``. No ROS import here.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
from msdpn_data.converters import ros_messages as rm

#: The ROS 1 types each input topic may have.
IMAGE_TYPES = ("sensor_msgs/Image", "sensor_msgs/CompressedImage")
SCAN_TYPES = ("sensor_msgs/LaserScan",)
CAMERA_INFO_TYPES = ("sensor_msgs/CameraInfo",)
#: ROS 2's field names that ROS 1 spells otherwise.
RENAMED = {"d": "D", "k": "K", "r": "R", "p": "P"}


def stamp_ns(header: Any) -> int:
    """A ROS 1 header's stamp in integer nanoseconds.

    Args:
        header: a ``std_msgs/Header`` (``stamp.secs``, ``stamp.nsecs``).
    """
    return int(header.stamp.secs) * 1_000_000_000 + int(header.stamp.nsecs)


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


def ros1_fields(fields: dict[str, Any]) -> dict[str, Any]:
    """The fields of :mod:`msdpn_bench.predict.ros_messages` (what ``predict --bag`` writes) for rospy's
    ROS 1 classes: ``uint8[]`` as ``bytes``, CameraInfo's ``D K R P`` upper-case.

    Args:
        fields: a message's fields (but its header), as ``*_fields`` give them.
    """
    out = {RENAMED.get(k, k): v for k, v in fields.items()}
    if "data" in out:
        out["data"] = np.ascontiguousarray(out["data"], dtype=np.uint8).tobytes()
    return out
