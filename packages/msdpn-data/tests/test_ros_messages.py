"""msdpn_data.ros.messages: a message means the same whichever ROS and client wrote it (rosbags'
messages of either ROS, rospy's with ``bytes`` data, ``secs``/``nsecs`` stamps and ``D K R P``)."""

from __future__ import annotations

import struct
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from msdpn_core.camera import PinholeCamera
from msdpn_data.files import SourceFormatError
from msdpn_data.image_header import compressed_size
from msdpn_data.ros import messages as rm
from msdpn_data.testing.image_bombs import BOMB_SIZE, bombs, jpeg_bomb, png_bomb
from rosbags.typesys import Stores, get_typestore


def test_image_decoding_honours_step_and_byte_order() -> None:
    t = get_typestore(Stores.ROS2_HUMBLE).types
    hdr = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=3, nanosec=5), frame_id="/cam")
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    padded = np.zeros((5, 24), np.uint8)  # 21 bytes of pixels + 3 of padding per row
    padded[:, :21] = rgb[:, :, ::-1].reshape(5, 21)
    msg = t["sensor_msgs/msg/Image"](header=hdr, height=5, width=7, encoding="bgr8", is_bigendian=0, step=24,
                                     data=padded.reshape(-1))
    np.testing.assert_array_equal(rm.decode_color(msg, "m"), rgb)
    assert rm.stamp_ns(msg) == 3_000_000_005 and rm.frame_id(msg) == "cam"
    mm = rng.integers(0, 5000, (5, 7)).astype(np.uint16)
    msg = t["sensor_msgs/msg/Image"](header=hdr, height=5, width=7, encoding="16UC1", is_bigendian=1, step=14,
                                     data=np.frombuffer(mm.astype(">u2").tobytes(), np.uint8))
    np.testing.assert_array_equal(rm.decode_depth(msg, "m"), mm.astype(np.float32) / np.float32(1000))
    m = np.array([[np.nan, np.inf, -1.0, 2.5]], np.float32)
    msg = t["sensor_msgs/msg/Image"](header=hdr, height=1, width=4, encoding="32FC1", is_bigendian=0, step=16,
                                     data=np.frombuffer(m.tobytes(), np.uint8))
    np.testing.assert_array_equal(rm.decode_depth(msg, "m"), [[0, 0, 0, 2.5]])
    short = t["sensor_msgs/msg/Image"](header=hdr, height=5, width=7, encoding="rgb8", is_bigendian=0, step=21,
                                       data=np.zeros(50, np.uint8))
    with pytest.raises(SourceFormatError, match="m: image 7x5 step 21 holds 50 bytes, expected 105"):
        rm.decode_color(short, "m")
    with pytest.raises(SourceFormatError, match="colour encoding 'yuv422' is not supported"):
        rm.decode_color(t["sensor_msgs/msg/Image"](header=hdr, height=1, width=1, encoding="yuv422",
                                                   is_bigendian=0, step=2, data=np.zeros(2, np.uint8)), "m")


def _raw(px: np.ndarray, encoding: str, step_pad: int = 0) -> SimpleNamespace:
    """A sensor_msgs/Image as rospy delivers it: ``data`` is ``bytes``."""
    h, w, c = px.shape
    rows = np.concatenate([px.reshape(h, w * c), np.zeros((h, step_pad), np.uint8)], axis=1)
    return SimpleNamespace(height=h, width=w, encoding=encoding, is_bigendian=0, step=w * c + step_pad,
                           data=rows.tobytes())


def test_images_as_rospy_delivers_them() -> None:
    rgb = np.random.default_rng(0).integers(0, 256, (6, 8, 3), dtype=np.uint8)
    np.testing.assert_array_equal(rm.decode_color(_raw(rgb, "rgb8"), "/img"), rgb)
    np.testing.assert_array_equal(rm.decode_color(_raw(rgb[:, :, ::-1].copy(), "bgr8", step_pad=8), "/img"), rgb)
    np.testing.assert_array_equal(rm.decode_color(_raw(rgb[:, :, :1].copy(), "mono8"), "/img"),
                                  np.repeat(rgb[:, :, :1], 3, axis=2))
    ok, png = cv2.imencode(".png", rgb[:, :, ::-1])
    assert ok
    np.testing.assert_array_equal(rm.decode_color(SimpleNamespace(format="png", data=png.tobytes()), "/img"), rgb)
    mm = np.array([[1500, 0], [65535, 250]], np.uint16)
    np.testing.assert_array_equal(rm.decode_depth(_raw(mm.view(np.uint8).reshape(2, 2, 2), "16UC1"), "/d"),
                                  mm.astype(np.float32) / np.float32(1000))
    with pytest.raises(SourceFormatError, match="/img.*colour encoding 'yuv422'"):
        rm.decode_color(_raw(rgb, "yuv422"), "/img")


def test_stamps_and_names_of_either_spelling() -> None:
    rospy_header = SimpleNamespace(stamp=SimpleNamespace(secs=1_600_000_000, nsecs=250_000_001), frame_id="/cam")
    rosbags_header = SimpleNamespace(stamp=SimpleNamespace(sec=1_600_000_000, nanosec=250_000_001), frame_id="cam")
    for header in (rospy_header, rosbags_header):
        msg = SimpleNamespace(header=header)
        assert rm.stamp_ns(msg) == 1_600_000_000_250_000_001 and rm.frame_id(msg) == "cam"
    assert rm.ros1_type(rm.CAMERA_INFO) == "sensor_msgs/CameraInfo"
    assert rm.ros1_names({"k": 1, "d": 2, "height": 3}) == {"K": 1, "D": 2, "height": 3}
    cam = PinholeCamera(fx=100.0, fy=101.0, cx=30.5, cy=22.0, width=64, height=48)
    for k, d in (("K", "D"), ("k", "d")):  # rospy's ROS 1 CameraInfo, rosbags' ROS 2 one
        info = SimpleNamespace(width=64, height=48, distortion_model="plumb_bob",
                               **{k: tuple(cam.K.reshape(-1)), d: (0.1, 0.0, 0.0, 0.0, 0.0)})
        got, dist, model = rm.decode_camera_info(info, "/info")
        np.testing.assert_allclose(got.K, cam.K)
        assert got.size == (48, 64) and dist.tolist() == [0.1, 0, 0, 0, 0] and model == "plumb_bob"


def test_a_compressed_images_size_is_read_from_its_header() -> None:
    rng = np.random.default_rng(1)
    for h, w in ((5, 7), (48, 64), (1, 3000)):
        bgr = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        for ext, flags in ((".png", []), (".jpg", []), (".jpg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])):
            ok, buf = cv2.imencode(ext, bgr, flags)
            assert ok and compressed_size(buf) == (h, w) and compressed_size(buf.tobytes()) == (h, w), ext
    jpeg = cv2.imencode(".jpg", bgr)[1].tobytes()
    # an APP1 segment holding a frame marker's bytes is skipped by its length; fill bytes before a marker
    app1 = b"\xff\xe1" + struct.pack(">H", 18) + b"Exif\0\0\xff\xc0\x00\x11\x08\x00\x01\x00\x01\x03"
    assert compressed_size(jpeg[:2] + app1 + b"\xff\xff" + jpeg[2:]) == (1, 3000)
    png = cv2.imencode(".png", bgr)[1].tobytes()
    for data in (b"", b"GIF89a" + bytes(20), png[:20], jpeg[:12], b"\xff\xd8\xff\xda" + bytes(20),
                 b"\xff\xd8\xff\xe0\x00\x00" + bytes(20)):
        assert compressed_size(data) is None, data[:8]
    with pytest.raises(rm.UndecodableImage, match="/img: CompressedImage .* holds no PNG or JPEG header"):
        rm.decode_color(SimpleNamespace(format="png", data=png[:20]), "/img")


def test_the_bombs_decode_to_the_size_they_declare() -> None:
    # the recipes at a tenth of the tests' size: what a decoder gives for them
    for data in (png_bomb(1500, 1300), jpeg_bomb(1500, 1300, 2_000)):
        assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR).shape == (1500, 1300, 3)
        assert compressed_size(data) == (1500, 1300) and len(data) < 10_000


def test_an_image_of_another_size_is_refused_before_it_is_decoded() -> None:
    for fmt, data in bombs().items():
        assert len(data) < 250_000 and compressed_size(data) == BOMB_SIZE
        msg = SimpleNamespace(format=fmt, data=np.frombuffer(data, np.uint8))
        with pytest.raises(rm.WrongImageSize, match="/img: image is 15000x15000 but the camera is 48x64"):
            rm.decode_color(msg, "/img", (48, 64))
        # no size expected: the pixel cap
        with pytest.raises(rm.WrongImageSize, match=f"15000x15000 .*more than {rm.MAX_PIXELS} pixels; not decoded"):
            rm.decode_color(msg, "/img")
        assert rm.WrongImageSize.reason == "image size"
    depth = SimpleNamespace(format="16UC1; compressedDepth png", data=struct.pack("<iff", 0, 0, 0) + bombs()["png"])
    assert rm.image_size(depth, "/d") == BOMB_SIZE
    with pytest.raises(rm.WrongImageSize, match="/d: image is 15000x15000 but the camera is 48x64"):
        rm.decode_depth(depth, "/d", (48, 64))
    # a raw Image: its fields, checked before its data is copied
    raw = SimpleNamespace(height=15000, width=15000, encoding="rgb8", is_bigendian=0, step=45000, data=bytes(64))
    with pytest.raises(rm.WrongImageSize, match="but the camera is 48x64"):
        rm.decode_color(raw, "/img", (48, 64))
    with pytest.raises(rm.WrongImageSize, match="more than"):
        rm.decode_color(raw, "/img")
    # of the size expected: decoded
    rgb = np.random.default_rng(2).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    png = SimpleNamespace(format="png", data=cv2.imencode(".png", rgb[:, :, ::-1])[1].tobytes())
    np.testing.assert_array_equal(rm.decode_color(png, "/img", (48, 64)), rgb)
