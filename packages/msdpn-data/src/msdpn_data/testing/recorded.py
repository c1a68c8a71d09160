"""A robot's recording as robots record it, around a real Hokuyo's scans.

What ``rosbag record`` of a RealSense and a Hokuyo writes on a robot whose camera goes through
image_transport: JPEG colour on ``/camera/color/image_raw/compressed`` at 15 Hz, its aligned
16UC1 depth as ``compressedDepth`` on ``/camera/aligned_depth_to_color/image_raw/compressedDepth``,
CameraInfo beside the base topic (``/camera/color/camera_info``), ``/tf_static``, and the real
7.5 Hz scans of :data:`~msdpn_data.testing.bags.REAL_HOKUYO` byte for byte (their frame, header
stamps and record times, the stamps 0.61 s ahead of the record times) on ``/scan``, where a
Hokuyo driver (``urg_node``) publishes them. The camera stamps on the scans' clock (on the
header stamps, every other image is 3 ms after a scan and the others about half a scan period
away) and is recorded 4 ms after its stamps, so the bag's record times put the scans 0.61 s
away from the images. The scene is :mod:`~msdpn_data.testing.bags`'s (a wall 3 m ahead, its
tf tree) at 480x640, the laser frame named as the real scans name it.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from msdpn_data.testing.bags import (
    COLOR_TOPIC,
    DEPTH_TOPIC,
    INFO_TOPIC,
    SCAN_TOPIC,
    TF_EDGES,
    Scene,
    _typestore,
    write_messages,
)

COMPRESSED_TOPIC = COLOR_TOPIC + "/compressed"
COMPRESSED_DEPTH_TOPIC = DEPTH_TOPIC + "/compressedDepth"
#: The camera's rate and the 480x640 scene it sees.
CAMERA_HZ = 15.0
SCENE = Scene(width=640, height=480)
#: The image's stamp after its scan's, and its record time after its stamp, seconds.
IMAGE_AFTER_SCAN = 0.003
RECORD_DELAY = 0.004


@dataclass(frozen=True)
class Recording:
    """What :func:`write_recording` wrote.

    Attributes:
        path: the ROS 1 bag.
        laser_frame: their frame.
        image_stamps: ``(N,)`` int64 ns, every image's header stamp.
        scan_stamps: ``(M,)`` int64 ns, every scan's header stamp.
        scan_lag: seconds, the median of the scans' header stamp minus record time.
    """

    path: Path
    laser_frame: str
    image_stamps: np.ndarray
    scan_stamps: np.ndarray
    scan_lag: float


def write_recording(path: Path, real: Path, scene: Scene = SCENE, camera_hz: float = CAMERA_HZ,
                    scans: slice = slice(None)) -> Recording:
    """Write the ROS 1 bag ``path`` around the LaserScans of the real ROS 1 bag ``real`` (see
    the module docstring; ``scans``: which of them, in order): images from the first scan's
    stamp to the last one's."""
    from rosbags.rosbag1 import Reader

    ts = _typestore("ros1")
    t = ts.types
    found: list[tuple[int, int, bytes]] = []  # record ns, header ns, the message's bytes
    frame = ""
    with Reader(real) as reader:
        for conn, rec, raw in reader.messages():
            if conn.msgtype == "sensor_msgs/msg/LaserScan":
                msg = ts.deserialize_ros1(raw, conn.msgtype)
                frame = msg.header.frame_id
                found.append((rec, msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, raw))
    kept = found[scans]
    first, last = kept[0][1], kept[-1][1]
    period = int(round(1e9 / camera_hz))
    stamps = np.arange(first + int(IMAGE_AFTER_SCAN * 1e9), last + 1, period, dtype=np.int64)

    def header(ns: int, frame_id: str):  # noqa: ANN202
        return t["std_msgs/msg/Header"](seq=0, frame_id=frame_id, stamp=t["builtin_interfaces/msg/Time"](
            sec=int(ns) // 1_000_000_000, nanosec=int(ns) % 1_000_000_000))

    opt = "camera_color_optical_frame"
    depth_png = _compressed_depth(scene.wall_depth())
    info = _camera_info(t, scene)
    messages = [(rec, SCAN_TOPIC, "sensor_msgs/msg/LaserScan", raw) for rec, _, raw in kept]
    for i, ns in enumerate(stamps):
        rec = int(ns + RECORD_DELAY * 1e9)
        ok, jpeg = cv2.imencode(".jpg", scene.rgb(i)[:, :, ::-1])
        assert ok
        for topic, typ, msg in (
            (COMPRESSED_TOPIC, "sensor_msgs/msg/CompressedImage", t["sensor_msgs/msg/CompressedImage"](
                header=header(ns, opt), format="rgb8; jpeg compressed bgr8", data=jpeg.reshape(-1))),
            (COMPRESSED_DEPTH_TOPIC, "sensor_msgs/msg/CompressedImage", t["sensor_msgs/msg/CompressedImage"](
                header=header(ns, opt), format="16UC1; compressedDepth png", data=depth_png)),
            (INFO_TOPIC, "sensor_msgs/msg/CameraInfo", t["sensor_msgs/msg/CameraInfo"](header=header(ns, opt), **info)),
        ):
            messages.append((rec, topic, typ, bytes(ts.serialize_ros1(msg, typ))))
    messages.append((kept[0][0] - 1_000_000_000, "/tf_static", "tf2_msgs/msg/TFMessage",
                     bytes(ts.serialize_ros1(_tf_static(t, header, kept[0][1], frame), "tf2_msgs/msg/TFMessage"))))
    write_messages(path, "ros1", sorted(messages, key=lambda m: m[0]))
    lag = float(np.median([h - r for r, h, _ in kept])) * 1e-9
    return Recording(path, frame, stamps, np.array([h for _, h, _ in kept], np.int64), lag)


def _compressed_depth(depth_m: np.ndarray) -> np.ndarray:
    """image_transport's ``compressedDepth`` of ``(H, W)`` metres: a 12-byte header, then a
    16-bit millimetre PNG."""
    ok, png = cv2.imencode(".png", np.rint(depth_m * 1000).astype(np.uint16))
    assert ok
    return np.frombuffer(struct.pack("<iff", 0, 0.0, 0.0) + png.tobytes(), np.uint8)


def _camera_info(t, scene: Scene) -> dict:  # noqa: ANN001
    k = scene.K
    return {"height": scene.height, "width": scene.width, "distortion_model": "plumb_bob", "D": np.zeros(5),
            "K": k.reshape(-1), "R": np.eye(3).reshape(-1), "P": np.c_[k, np.zeros(3)].reshape(-1),
            "binning_x": 0, "binning_y": 0,
            "roi": t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)}


def _tf_static(t, header, stamp: int, laser_frame: str):  # noqa: ANN001, ANN202
    """The scene's tf tree, its laser frame named ``laser_frame``."""
    edges = []
    for parent, child, tr, q in TF_EDGES:
        edges.append(t["geometry_msgs/msg/TransformStamped"](
            header=header(stamp, parent), child_frame_id=laser_frame if child == "laser" else child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=tr[0], y=tr[1], z=tr[2]),
                rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))))
    return t["tf2_msgs/msg/TFMessage"](transforms=edges)
