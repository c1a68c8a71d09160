"""What predict --bag writes, in rospy's spelling: the node publishes the same messages.

(The decoders, which take rospy's messages as they come, are msdpn-data's:
packages/msdpn-data/tests/test_ros_messages.py.)"""

from __future__ import annotations

import cv2
import numpy as np
from msdpn_bench.predict import DepthFrame, RigFrame
from msdpn_bench.predict import ros_messages as ros_output
from msdpn_core.calibration import LaserSpec, Rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform
from msdpn_ros.messages import CAMERA_INFO_TYPES, IMAGE_TYPES, SCAN_TYPES, ros1_fields


def test_fields_for_rospy() -> None:
    depth = np.array([[1.5, 0.0], [np.inf, 2.25]], np.float32)
    cam = PinholeCamera(fx=100.0, fy=101.0, cx=30.5, cy=22.0, width=64, height=48)
    scan = LaserScan(np.ones(3, np.float32), -0.1, 0.1, 0.02, 20.0)
    frame = RigFrame(rgb=np.zeros((48, 64, 3), np.uint8), scan=scan,
                     rig=Rig(cam, RigidTransform.identity(), LaserSpec.from_scan(scan)),
                     stamp=1.6e9, stamp_ns=1_600_000_000_250_000_001, frame_id="/camera_optical")
    out = DepthFrame(frame, depth, cam, {})  # a 2x2 depth as the model made it, published as it is
    messages = list(ros_output.output_messages(out, None, with_preview=False, output_size="model"))
    assert [(m.topic, m.msgtype) for m in messages] == [(ros_output.DEPTH_TOPIC, "sensor_msgs/msg/Image"),
                                                        (ros_output.CAMERA_INFO_TOPIC, "sensor_msgs/msg/CameraInfo")]
    assert {(m.stamp_ns, m.frame_id) for m in messages} == {(1_600_000_000_250_000_001, "/camera_optical")}
    f = ros1_fields(messages[0].fields)
    assert isinstance(f["data"], bytes) and (f["encoding"], f["step"]) == ("32FC1", 8)
    np.testing.assert_array_equal(np.frombuffer(f["data"], "<f4").reshape(2, 2), [[1.5, np.nan], [np.nan, 2.25]])
    f = ros1_fields(messages[1].fields)
    assert {"D", "K", "R", "P"} <= set(f) and not {"d", "k", "r", "p"} & set(f)
    np.testing.assert_array_equal(np.reshape(f["K"], (3, 3)), cam.K)
    f = ros1_fields(ros_output.preview_fields(np.zeros((4, 6, 3), np.uint8)))
    assert f["format"] == "jpeg" and cv2.imdecode(np.frombuffer(f["data"], np.uint8), cv2.IMREAD_COLOR).shape == (4, 6, 3)


def test_ros1_type_names() -> None:
    assert IMAGE_TYPES == ("sensor_msgs/Image", "sensor_msgs/CompressedImage")
    assert (SCAN_TYPES, CAMERA_INFO_TYPES) == (("sensor_msgs/LaserScan",), ("sensor_msgs/CameraInfo",))
