"""Decoding images as rospy delivers them; what predict --bag writes, in rospy's spelling."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from msdpn_bench.predict import ros_messages as ros_output
from msdpn_core.camera import PinholeCamera
from msdpn_data.files import SourceFormatError
from msdpn_ros.messages import decode_image, ros1_fields, stamp_ns


def test_fields_for_rospy() -> None:
    depth = np.array([[1.5, 0.0], [np.inf, 2.25]], np.float32)
    f = ros1_fields(ros_output.depth_image_fields(depth))
    assert isinstance(f["data"], bytes) and (f["encoding"], f["step"]) == ("32FC1", 8)
    np.testing.assert_array_equal(np.frombuffer(f["data"], "<f4").reshape(2, 2), [[1.5, np.nan], [np.nan, 2.25]])
    cam = PinholeCamera(fx=100.0, fy=101.0, cx=30.5, cy=22.0, width=64, height=48)
    f = ros1_fields(ros_output.camera_info_fields(cam))
    assert {"D", "K", "R", "P"} <= set(f) and not {"d", "k", "r", "p"} & set(f)
    np.testing.assert_array_equal(np.reshape(f["K"], (3, 3)), cam.K)
    f = ros1_fields(ros_output.preview_fields(np.zeros((4, 6, 3), np.uint8)))
    assert f["format"] == "jpeg" and cv2.imdecode(np.frombuffer(f["data"], np.uint8), cv2.IMREAD_COLOR).shape == (4, 6, 3)


def _raw(px: np.ndarray, encoding: str, step_pad: int = 0) -> SimpleNamespace:
    """A sensor_msgs/Image as rospy delivers it: ``data`` is ``bytes``."""
    h, w, c = px.shape
    rows = np.concatenate([px.reshape(h, w * c), np.zeros((h, step_pad), np.uint8)], axis=1)
    return SimpleNamespace(height=h, width=w, encoding=encoding, is_bigendian=0, step=w * c + step_pad,
                           data=rows.tobytes())


def test_images_as_rospy_delivers_them() -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (6, 8, 3), dtype=np.uint8)
    np.testing.assert_array_equal(decode_image(_raw(rgb, "rgb8"), "/img"), rgb)
    np.testing.assert_array_equal(decode_image(_raw(rgb[:, :, ::-1].copy(), "bgr8", step_pad=8), "/img"), rgb)
    np.testing.assert_array_equal(decode_image(_raw(rgb[:, :, :1].copy(), "mono8"), "/img"),
                                  np.repeat(rgb[:, :, :1], 3, axis=2))
    ok, png = cv2.imencode(".png", rgb[:, :, ::-1])
    assert ok
    np.testing.assert_array_equal(decode_image(SimpleNamespace(format="png", data=png.tobytes()), "/img"), rgb)
    with pytest.raises(SourceFormatError, match="/img.*colour encoding 'yuv422'"):
        decode_image(_raw(rgb, "yuv422"), "/img")


def test_stamp_ns() -> None:
    header = SimpleNamespace(stamp=SimpleNamespace(secs=1_600_000_000, nsecs=250_000_001))
    assert stamp_ns(header) == 1_600_000_000_250_000_001
