"""rospy's messages in and out: the types the node takes, and what it publishes in rospy's spelling.

Decoding is msdpn-data's (:mod:`msdpn_data.ros.messages`, the decoders ``convert rosbag`` uses,
which take rospy's messages as they come), so an image or scan means the same to the node as to
a conversion. The outputs are :func:`msdpn_bench.predict.ros_messages.output_messages`', the
ones ``predict --bag`` writes into an MCAP or a bag (REP 118 depth, its CameraInfo, the preview);
rospy's (genpy's) classes take them with ``uint8[]`` fields as ``bytes`` and CameraInfo's
matrices as ROS 1's ``D K R P``. No ROS import here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from msdpn_data.ros import messages as rm

#: The ROS 1 types each input topic may have.
IMAGE_TYPES = tuple(rm.ros1_type(t) for t in rm.IMAGE_TYPES)
SCAN_TYPES = (rm.ros1_type(rm.LASER_SCAN),)
CAMERA_INFO_TYPES = (rm.ros1_type(rm.CAMERA_INFO),)


def ros1_fields(fields: dict[str, Any]) -> dict[str, Any]:
    """A message's fields as :func:`~msdpn_bench.predict.ros_messages.output_messages` gives them
    (what ``predict --bag`` writes), for rospy's ROS 1 classes: ``uint8[]`` as ``bytes``,
    CameraInfo's ``D K R P`` upper-case.

    Args:
        fields: a message's fields (but its header).
    """
    out = rm.ros1_names(fields)
    if "data" in out:
        out["data"] = np.ascontiguousarray(out["data"], dtype=np.uint8).tobytes()
    return out
