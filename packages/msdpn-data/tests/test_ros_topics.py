"""image_transport's names: a stream's raw and compressed topics, and its CameraInfo beside them."""

from __future__ import annotations

from msdpn_data.ros.topics import base_topic, camera_info_beside, transported


def test_camera_info_beside_the_base_topic() -> None:
    assert camera_info_beside("/camera/color/image_raw") == "/camera/color/camera_info"
    assert camera_info_beside("/camera/color/image_raw/compressed") == "/camera/color/camera_info"
    assert camera_info_beside("/camera/depth/image_raw/compressedDepth") == "/camera/depth/camera_info"
    assert camera_info_beside("image") == "camera_info"  # a relative topic in the node's namespace
    assert camera_info_beside("image/compressed") == "camera_info"


def test_base_topic() -> None:
    assert base_topic("/a/image_raw/compressed") == "/a/image_raw"
    assert base_topic("/a/image_raw/compressedDepth") == "/a/image_raw"
    assert base_topic("/a/compressed_images") == "/a/compressed_images"
    assert base_topic("compressed") == "compressed"  # a topic named so, not a transport


def test_a_stream_is_found_raw_or_compressed() -> None:
    raw, comp = "/camera/color/image_raw", "/camera/color/image_raw/compressed"
    assert transported(raw, "image", {raw, comp}) == (raw, None)  # both: the raw one, lossless
    topic, note = transported(raw, "image", {comp})
    assert topic == comp and note == (f"image topic {comp}: image_transport's compressed transport of {raw}, "
                                      f"which is not there")
    depth = "/camera/aligned_depth_to_color/image_raw"
    assert transported(depth, "depth", {depth + "/compressedDepth"})[0] == depth + "/compressedDepth"
    assert transported(depth, "depth", {depth + "/compressed"}) == (depth, None)  # a depth stream's is compressedDepth
    assert transported("/scan", "scan", {"/scan/compressed"}) == ("/scan", None)  # scans have no transports
    assert transported(raw, "image", {"/other"}) == (raw, None)
