"""The fields of what the node publishes, and decoding images as rospy delivers them."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from msdpn_core.camera import PinholeCamera
from msdpn_data.colour import colourise_depth
from msdpn_data.files import SourceFormatError
from msdpn_ros.messages import (
    camera_info_fields,
    decode_image,
    depth_image_fields,
    preview_fields,
    stamp_seconds,
)


def test_depth_is_32fc1_metres_with_nan_for_no_value() -> None:
    depth = np.array([[1.5, 0.0, -1.0], [np.inf, 2.25, 10.0]], np.float32)
    f = depth_image_fields(depth)
    assert (f["height"], f["width"], f["encoding"], f["is_bigendian"], f["step"]) == (2, 3, "32FC1", 0, 12)
    back = np.frombuffer(f["data"], "<f4").reshape(2, 3)
    np.testing.assert_array_equal(back, [[1.5, np.nan, np.nan], [np.nan, 2.25, 10.0]])


def test_camera_info_is_the_predicted_camera() -> None:
    cam = PinholeCamera(fx=100.0, fy=101.0, cx=30.5, cy=22.0, width=64, height=48, skew=0.5)
    f = camera_info_fields(cam)
    assert (f["width"], f["height"], f["distortion_model"], f["D"]) == (64, 48, "plumb_bob", [0.0] * 5)
    np.testing.assert_array_equal(np.reshape(f["K"], (3, 3)), cam.K)
    np.testing.assert_array_equal(np.reshape(f["P"], (3, 4)), np.c_[cam.K, np.zeros(3)])
    np.testing.assert_array_equal(np.reshape(f["R"], (3, 3)), np.eye(3))


def test_preview_is_a_jpeg_of_the_depth_size() -> None:
    depth = np.linspace(0.5, 5.0, 48 * 64, dtype=np.float32).reshape(48, 64)
    f = preview_fields(depth)
    img = cv2.imdecode(np.frombuffer(f["data"], np.uint8), cv2.IMREAD_COLOR)
    assert f["format"] == "jpeg" and img.shape == (48, 64, 3)
    # msdpn's one colour scale on the depth's own range (near red, far blue), up to JPEG's loss
    want = colourise_depth(depth, 0.5, 5.0)[:, :, ::-1]
    assert np.abs(img.astype(int) - want).mean() < 4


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


def test_stamp_seconds() -> None:
    header = SimpleNamespace(stamp=SimpleNamespace(secs=1_600_000_000, nsecs=250_000_000))
    assert stamp_seconds(header) == 1_600_000_000.25
