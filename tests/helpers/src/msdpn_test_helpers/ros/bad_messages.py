"""Recordings with bad messages among good frames, for the node's robustness test.

:func:`robot_bags` writes two ROS 1 bags of a real recording's scans (each with an image 3 ms
after it, 0.2 s apart): ``played`` holds good frames, then each bad message the node must skip,
then frames it must publish (a scan with no returns, one with no beams at all) and good frames
again; ``reference`` holds the frames the node must publish, as ``msdpn-bench predict --bag``
predicts them (the scan without beams as a scan of the rig's beams, none with a return).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from msdpn_data.testing.bags import COLOR_TOPIC, Scene, write_messages
from msdpn_data.testing.image_bombs import bombs

#: The image topic of the CompressedImage bags.
COMPRESSED_TOPIC = COLOR_TOPIC + "/compressed"
#: Seconds between two frames of the bags.
PERIOD = 0.2
#: The optical frame of the images.
OPTICAL = "camera_color_optical_frame"


@dataclass(frozen=True)
class RobotBags:
    """What :func:`robot_bags` wrote.

    Attributes:
        played: the bag to play into the node.
        reference: its frames the node must publish, for ``predict --bag``.
        published: their image stamps, ns, in order.
        skipped: the frames the node must skip, by reason.
        image_topic: the image topic.
    """

    played: Path
    reference: Path
    published: list[int]
    skipped: dict[str, int]
    image_topic: str


def robot_bags(dest: Path, real: Path, scene: Scene, compressed: bool = False) -> RobotBags:
    """Write the two bags (see the module) into ``dest`` from the ROS 1 bag ``real``'s scans.

    Args:
        dest: a folder.
        real: a ROS 1 recording with a ``sensor_msgs/LaserScan`` topic.
        scene: the images' size and pixels.
        compressed: PNG ``CompressedImage`` s on :data:`COMPRESSED_TOPIC` (bad: one that does not
            decode, a PNG and a JPEG that declare 15000x15000 pixels in 200 KB), else raw ``rgb8`` Images on ``COLOR_TOPIC`` (bad: an unsupported encoding,
            short data, another size, a stamp going backwards; scans of another beam count or
            angles).
    """
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    t = ts.types
    with Reader(real) as reader:
        conn = next(c for c in reader.connections if c.msgtype == "sensor_msgs/msg/LaserScan")
        scans = [ts.deserialize_ros1(raw, conn.msgtype) for _, _, raw in reader.messages(connections=[conn])]
    t0 = int(scans[0].header.stamp.sec) * 1_000_000_000
    image_topic = COMPRESSED_TOPIC if compressed else COLOR_TOPIC

    def header(ns: int, frame: str):  # noqa: ANN202
        return t["std_msgs/msg/Header"](seq=0, frame_id=frame, stamp=t["builtin_interfaces/msg/Time"](
            sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000))

    def scan(k: int, ns: int, ranges: np.ndarray | None = None, angle_shift: float = 0.0):  # noqa: ANN202
        s = scans[k % len(scans)]
        r = np.asarray(s.ranges if ranges is None else ranges, np.float32)
        return t["sensor_msgs/msg/LaserScan"](
            header=header(ns, s.header.frame_id), angle_min=s.angle_min + angle_shift,
            angle_max=s.angle_min + angle_shift + max(len(r) - 1, 0) * s.angle_increment,
            angle_increment=s.angle_increment, time_increment=s.time_increment, scan_time=s.scan_time,
            range_min=s.range_min, range_max=s.range_max, ranges=r, intensities=np.zeros(0, np.float32))

    def image(k: int, ns: int, encoding: str = "rgb8", cut: bool = False, size: tuple[int, int] | None = None,  # noqa: ANN202
              bomb: str | None = None):
        px = scene.rgb(k)
        if size is not None:
            px = cv2.resize(px, (size[1], size[0]), interpolation=cv2.INTER_AREA)
        if compressed:
            ok, buf = cv2.imencode(".png", px[:, :, ::-1])
            data = np.frombuffer(b"not a PNG", np.uint8) if cut else buf.reshape(-1)
            if bomb is not None:
                data = np.frombuffer(bombs()[bomb], np.uint8)
            return "sensor_msgs/msg/CompressedImage", t["sensor_msgs/msg/CompressedImage"](
                header=header(ns, OPTICAL), format=bomb or "png", data=data)
        if encoding == "16UC1":
            px = np.zeros(px.shape[:2] + (1,), np.uint16)
        h, w, c = px.shape
        data = np.ascontiguousarray(px).view(np.uint8).reshape(-1)
        return "sensor_msgs/msg/Image", t["sensor_msgs/msg/Image"](
            header=header(ns, OPTICAL), height=h, width=w, encoding=encoding, is_bigendian=0,
            step=w * c * px.dtype.itemsize, data=data[: data.size // 2] if cut else data)

    no_return = np.zeros(len(scans[0].ranges), np.float32)  # a Hokuyo's no-return
    # per frame: (what the node must do, its scan or None, its image kind)
    if compressed:
        plan = [("good", {}, {})] * 3 + [("undecodable image", {}, {"cut": True}), ("image size", {}, {"bomb": "png"}),
                                         ("image size", {}, {"bomb": "jpeg"})] + [("good", {}, {})] * 3
    else:
        plan = ([("good", {}, {})] * 3 + [
            ("unsupported encoding", {}, {"encoding": "16UC1"}),
            ("short image data", {}, {"cut": True}),
            ("image size", {}, {"size": (scene.height // 2, scene.width // 2)}),
            ("scan layout", {"ranges": np.asarray(scans[0].ranges, np.float32)[:-8]}, {}),
            ("scan layout", {"angle_shift": 0.1}, {}),
            ("stamp backwards", None, {}),
            ("good", {"ranges": no_return}, {}),  # no returns: valid
            ("no beams", {"ranges": np.zeros(0, np.float32)}, {}),  # no returns at all: valid
        ] + [("good", {}, {})] * 3)
    played, reference, published = [], [], []
    for k, (what, scan_args, image_args) in enumerate(plan):
        ns = t0 + int(round(k * PERIOD * 1e9))
        image_ns = ns + 3_000_000 if what != "stamp backwards" else ns - int(round(1.5 * PERIOD * 1e9))
        messages = [] if scan_args is None else [(ns, conn.topic, "sensor_msgs/msg/LaserScan", scan(k, ns, **scan_args))]
        # recorded in frame order, whatever the header says (the bag is played in record order)
        messages.append((ns + 3_000_000, image_topic, *image(k, image_ns, **image_args)))
        played += messages
        if what in ("good", "no beams"):
            published.append(image_ns)
            if what == "no beams":  # as the node predicts it: the rig's beams, none with a return
                messages = [(ns, conn.topic, "sensor_msgs/msg/LaserScan", scan(k, ns, np.full_like(no_return, np.inf))),
                            messages[1]]
            reference += messages
    for path, messages in ((dest / "played.bag", played), (dest / "reference.bag", reference)):
        write_messages(path, "ros1", [(ns, topic, typ, ts.serialize_ros1(m, typ)) for ns, topic, typ, m in messages])
    skipped = Counter(what for what, _, _ in plan if what not in ("good", "no beams"))
    return RobotBags(dest / "played.bag", dest / "reference.bag", published, dict(skipped), image_topic)
