"""Real ROS bags for the tests and the benchmark, written with rosbags' own writers.

The scene: a robot facing a flat wall at ``x = WALL_X`` (base_link, metres). A camera on a mast,
pitched down, sees it; a Hokuyo-like laser below it scans it. The tf tree is
``base_link -> camera_link -> camera_color_optical_frame`` and ``base_link -> laser``. Every
geometric quantity here is computed with plain 4x4 matrices, independently of msdpn_core.
"""

from __future__ import annotations

import shutil
import struct
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

WALL_X = 3.0
# (parent, child, translation, quaternion xyzw)
OPTICAL_Q = (-0.5, 0.5, -0.5, 0.5)  # REP-103 body axes -> optical axes (z forward, x right, y down)
_q = np.array([0.02, 0.0, 0.015, 1.0])
LASER_Q = tuple(float(x) for x in _q / np.linalg.norm(_q))  # rolled and yawed a little
PITCH = 0.12  # the camera looks down by this much (rad)
TF_EDGES = [
    ("base_link", "camera_link", (0.05, 0.02, 0.40), (0.0, np.sin(PITCH / 2), 0.0, np.cos(PITCH / 2))),
    ("camera_link", "camera_color_optical_frame", (0.0, 0.015, 0.0), OPTICAL_Q),
    ("base_link", "laser", (0.10, 0.0, 0.20), LASER_Q),
]
LASER_FOV_DEG = 60.0  # the wall is seen by beams within +-60 deg of the base's x axis


def quat_matrix(q: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def homogeneous(t: tuple[float, float, float], q: tuple[float, float, float, float]) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = quat_matrix(q), t
    return m


def base_to(child: str) -> np.ndarray:
    """``T_base_child`` (maps child points into base_link) by walking TF_EDGES."""
    parent = {c: (p, homogeneous(t, q)) for p, c, t, q in TF_EDGES}
    m = np.eye(4)
    while child != "base_link":
        p, t = parent[child]
        m = t @ m
        child = p
    return m


def laser_to_optical() -> np.ndarray:
    """The expected 4x4 ``T_optical_laser``."""
    return np.linalg.inv(base_to("camera_color_optical_frame")) @ base_to("laser")


@dataclass
class Scene:
    """Sizes, intrinsics, timing and what each stream holds."""

    width: int = 64
    height: int = 48
    beams: int = 271  # 270 deg at 1 deg
    frames: int = 6
    image_period: float = 0.1
    scan_period: float = 0.025
    scan_offset: float = 0.003
    drop_scans_near: tuple[int, ...] = ()  # images that get no scan within 12.5 ms
    drop_depth: tuple[int, ...] = ()  # images that get no depth
    t0: float = 1_600_000_000.0
    fx_scale: float = 0.8

    @property
    def K(self) -> np.ndarray:  # noqa: N802
        f = self.fx_scale * self.width
        return np.array([[f, 0.0, (self.width - 1) / 2], [0.0, f, (self.height - 1) / 2 + 1.5], [0, 0, 1]])

    @property
    def angle_min(self) -> float:
        return -np.radians(135.0)

    @property
    def angle_increment(self) -> float:
        return np.radians(270.0) / (self.beams - 1)

    def image_times(self) -> np.ndarray:
        return self.t0 + np.arange(self.frames) * self.image_period

    def scan_times(self) -> np.ndarray:
        n = int(np.ceil(self.frames * self.image_period / self.scan_period)) + 2
        t = self.t0 - self.scan_period + self.scan_offset + np.arange(n) * self.scan_period
        img = self.image_times()
        for i in self.drop_scans_near:
            t = t[np.abs(t - img[i]) > 0.0125 + 1e-6]
        return t

    def rgb(self, i: int) -> np.ndarray:
        """``(H, W, 3)`` uint8 RGB, different per frame."""
        v, u = np.mgrid[0 : self.height, 0 : self.width]
        return np.stack([(u * 4 + i * 7) % 256, (v * 5 + i) % 256, ((u + v) * 3) % 256], -1).astype(np.uint8)

    def wall_depth(self) -> np.ndarray:
        """``(H, W)`` metres: the optical-frame z of the wall at each pixel centre."""
        t = base_to("camera_color_optical_frame")
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(self.K).T  # z = 1
        d_base = rays @ t[:3, :3].T
        s = (WALL_X - t[0, 3]) / d_base[..., 0]
        return s.astype(np.float32)

    def wall_ranges(self) -> np.ndarray:
        """``(beams,)`` float32 metres; 0 (a Hokuyo's no-return) outside the wall's field of view."""
        t = base_to("laser")
        a = self.angle_min + np.arange(self.beams) * self.angle_increment
        d_base = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], -1) @ t[:3, :3].T
        with np.errstate(divide="ignore"):
            r = (WALL_X - t[0, 3]) / d_base[:, 0]
        seen = np.abs(np.degrees(np.arctan2(d_base[:, 1], d_base[:, 0]))) < LASER_FOV_DEG
        return np.where(seen, r, 0.0).astype(np.float32)


@dataclass
class BagSpec:
    fmt: str = "ros1"  # "ros1" | "sqlite3" | "mcap" (ROS 2 folders) | "mcap-file" (a bare .mcap)
    color: str = "rgb8"  # rgb8 | bgr8 | mono8 | png | jpeg
    depth: str | None = "16UC1"  # 16UC1 | 32FC1 | compressedDepth | None
    camera_info: bool = True
    tf_static: bool = True
    info_size: tuple[int, int] | None = None  # CameraInfo (w, h) when it should differ from the images
    empty_scans: bool = False
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    latency: dict[str, float] = field(default_factory=dict)  # topic -> extra recording delay (s)
    scene: Scene = field(default_factory=Scene)


COLOR_TOPIC = "/camera/color/image_raw"
DEPTH_TOPIC = "/camera/aligned_depth_to_color/image_raw"
INFO_TOPIC = "/camera/color/camera_info"
SCAN_TOPIC = "/scan"


def _typestore(fmt: str):  # noqa: ANN202
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if fmt != "ros1":
        return get_typestore(Stores.ROS2_HUMBLE)
    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    return ts


def write_bag(path: Path, spec: BagSpec) -> Path:
    """Write the bag; returns what to pass to the converter (the .bag file, the ROS 2 folder or
    the bare .mcap file)."""
    ts = _typestore(spec.fmt)
    t = ts.types
    sc = spec.scene
    ros1 = spec.fmt == "ros1"

    def stamp(sec: float):  # noqa: ANN202
        ns = int(round(sec * 1e9))
        return t["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(sec: float, frame: str):  # noqa: ANN202
        h = t["std_msgs/msg/Header"]
        return h(seq=0, stamp=stamp(sec), frame_id=frame) if ros1 else h(stamp=stamp(sec), frame_id=frame)

    def ser(msg: object, typ: str) -> bytes:
        return ts.serialize_ros1(msg, typ) if ros1 else ts.serialize_cdr(msg, typ)

    msgs: list[tuple[str, str, float, object]] = []  # topic, type, time, message
    img_t = sc.image_times()
    opt = "camera_color_optical_frame"
    for i, ti in enumerate(img_t):
        typ, m = _color_image(t, header(ti, opt), sc.rgb(i), spec.color)
        msgs.append((COLOR_TOPIC, typ, ti, m))
        if spec.depth and i not in sc.drop_depth:
            d = sc.wall_depth()
            mm = np.rint(d * 1000).astype(np.uint16)
            if spec.depth == "compressedDepth":  # image_transport: 12-byte config header, then a PNG
                ok, buf = cv2.imencode(".png", mm)
                data = np.frombuffer(struct.pack("<iff", 0, 0.0, 0.0) + buf.tobytes(), np.uint8)
                m = t["sensor_msgs/msg/CompressedImage"](header=header(ti, opt), format="16UC1; compressedDepth png",
                                                         data=data)
                msgs.append((DEPTH_TOPIC, "sensor_msgs/msg/CompressedImage", ti, m))
            else:
                px = (mm if spec.depth == "16UC1" else d)[:, :, None]
                msgs.append((DEPTH_TOPIC, "sensor_msgs/msg/Image", ti, _image(t, header(ti, opt), px, spec.depth)))
        if spec.camera_info:
            w, h = spec.info_size or (sc.width, sc.height)
            k = sc.K.reshape(-1)
            p = np.c_[sc.K, np.zeros(3)].reshape(-1)
            fields = {"D" if ros1 else "d": np.array(spec.distortion), "K" if ros1 else "k": k,
                      "R" if ros1 else "r": np.eye(3).reshape(-1), "P" if ros1 else "p": p}
            roi = t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
            m = t["sensor_msgs/msg/CameraInfo"](header=header(ti, opt), height=h, width=w,
                                                distortion_model="plumb_bob", binning_x=0, binning_y=0,
                                                roi=roi, **fields)
            msgs.append((INFO_TOPIC, "sensor_msgs/msg/CameraInfo", ti, m))
    ranges = sc.wall_ranges()
    for ts_ in sc.scan_times():
        r = np.zeros(0, np.float32) if spec.empty_scans else ranges
        m = t["sensor_msgs/msg/LaserScan"](
            header=header(ts_, "laser"), angle_min=sc.angle_min,
            angle_max=sc.angle_min + (sc.beams - 1) * sc.angle_increment, angle_increment=sc.angle_increment,
            time_increment=0.0, scan_time=sc.scan_period, range_min=0.02, range_max=20.0, ranges=r,
            intensities=np.zeros(0, np.float32))
        msgs.append((SCAN_TOPIC, "sensor_msgs/msg/LaserScan", ts_, m))
    if spec.tf_static:
        tfs = []
        for parent, child, tr, q in TF_EDGES:
            tfs.append(t["geometry_msgs/msg/TransformStamped"](
                header=header(sc.t0 - 1.0, parent), child_frame_id=child,
                transform=t["geometry_msgs/msg/Transform"](
                    translation=t["geometry_msgs/msg/Vector3"](x=tr[0], y=tr[1], z=tr[2]),
                    rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))))
        msgs.append(("/tf_static", "tf2_msgs/msg/TFMessage", sc.t0 - 1.0, t["tf2_msgs/msg/TFMessage"](transforms=tfs)))
    # the bag records each message a little after its header stamp, as a real recorder does
    timed = sorted(((sec + 0.004 + spec.latency.get(topic, 0.0), topic, typ, m) for topic, typ, sec, m in msgs),
                   key=lambda x: x[0])
    return write_messages(path, spec.fmt, [(int(round(sec * 1e9)), topic, typ, ser(m, typ))
                                           for sec, topic, typ, m in timed])


def write_messages(path: Path, fmt: str, messages: list[tuple[int, str, str, bytes]]) -> Path:
    """Write serialised messages ``(record time ns, topic, type, bytes)`` as a bag of ``fmt``
    (:class:`BagSpec`'s); a bare .mcap is the storage file of a ROS 2 folder, moved out of it.
    Returns ``path``."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    ts = _typestore(fmt)
    folder = path.with_name(path.name + ".folder") if fmt == "mcap-file" else path
    if fmt == "ros1":
        writer = Writer1(path)
    else:
        plugin = StoragePlugin.SQLITE3 if fmt == "sqlite3" else StoragePlugin.MCAP
        writer = Writer2(folder, version=9, storage_plugin=plugin)
    conns: dict[str, object] = {}
    with writer:
        for ns, topic, typ, raw in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, typ, typestore=ts)
            writer.write(conns[topic], ns, raw)
    if fmt == "mcap-file":
        (folder / f"{folder.name}.mcap").rename(path)
        shutil.rmtree(folder)
    return path


def _color_image(t, hdr, rgb: np.ndarray, color: str, instead: tuple[str, bytes] | None = None):  # noqa: ANN001, ANN202
    """``(type, message)`` of ``rgb`` as :class:`BagSpec`'s ``color`` says (``png``, ``jpeg``: a
    CompressedImage, of the format and bytes ``instead`` where given)."""
    if color in ("png", "jpeg"):
        if instead is None:
            ok, buf = cv2.imencode("." + ("jpg" if color == "jpeg" else "png"), rgb[:, :, ::-1])
            assert ok
            instead = (color, buf.tobytes())
        return "sensor_msgs/msg/CompressedImage", t["sensor_msgs/msg/CompressedImage"](
            header=hdr, format=instead[0], data=np.frombuffer(instead[1], np.uint8))
    px = {"rgb8": rgb, "bgr8": rgb[:, :, ::-1], "mono8": rgb[:, :, :1]}[color]
    return "sensor_msgs/msg/Image", _image(t, hdr, px, color)


def _image(t, hdr, px: np.ndarray, encoding: str):  # noqa: ANN001, ANN202
    h, w, c = px.shape
    data = np.ascontiguousarray(px).view(np.uint8).reshape(-1)
    return t["sensor_msgs/msg/Image"](header=hdr, height=h, width=w, encoding=encoding, is_bigendian=0,
                                      step=w * c * px.dtype.itemsize, data=data)


def bag_name(fmt: str) -> str:
    return {"ros1": "robot.bag", "mcap-file": "robot.mcap"}.get(fmt, f"robot_{fmt}")


#: The real Hokuyo recording of the shared data folder (leg_tracker, BSD-3-Clause), and the
#: excerpt of it committed beside the tests.
REAL_HOKUYO = "rosbag-real-hokuyo/positive_2.bag"
HOKUYO_EXCERPT = "hokuyo-leg_tracker/right_scan-first-24.bag"


def excerpt_scans(src: Path, dest: Path, count: int) -> Path:
    """Copy the first ``count`` LaserScan messages of the ROS 1 bag ``src`` into ``dest``, byte
    for byte: topic, message definition, serialised messages and record times as they were."""
    from rosbags.rosbag1 import Reader, Writer

    with Reader(src) as reader, Writer(dest) as writer:
        conns = {}
        for conn, t, raw in reader.messages():
            if conn.msgtype != "sensor_msgs/msg/LaserScan":
                continue
            if conn.id not in conns:
                conns[conn.id] = _copy_connection(writer, conn)
            writer.write(conns[conn.id], t, raw)
            count -= 1
            if count == 0:
                break
    return dest


def bag_around_real_scans(path: Path, real: Path, scene: Scene, offset: float = 0.003, fmt: str = "ros1",
                          color: str = "rgb8", replace: dict[int, tuple[str, bytes]] | None = None) -> list:
    """A bag holding every LaserScan of the real ROS 1 bag ``real`` (its topic, frame, header
    stamps and record times), and for each scan a ``scene``-sized colour image stamped
    ``offset`` seconds after the scan's header stamp and recorded as far after its record
    time: no depth, CameraInfo or tf (a rig file gives the geometry). ``fmt`` and ``color`` are
    :class:`BagSpec`'s: a ROS 1 bag copies the scans byte for byte; a ROS 2 bag (folder or bare
    .mcap) holds the same scans as ROS 2 messages. ``replace``: image number -> the format and
    bytes its CompressedImage holds instead. Returns the real scans, deserialised, in order."""
    from rosbags.rosbag1 import Reader, Writer

    ts = _typestore("ros1")
    out = ts if fmt == "ros1" else _typestore(fmt)
    t = out.types
    scans, messages = [], []
    with Reader(real) as reader:
        for conn, rec, raw in reader.messages():
            if conn.msgtype != "sensor_msgs/msg/LaserScan":
                continue
            scan = ts.deserialize_ros1(raw, conn.msgtype)
            ns = scan.header.stamp.sec * 1_000_000_000 + scan.header.stamp.nanosec + int(offset * 1e9)
            stamp = t["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            hdr = (t["std_msgs/msg/Header"](seq=0, frame_id="camera_color_optical_frame", stamp=stamp) if fmt == "ros1"
                   else t["std_msgs/msg/Header"](frame_id="camera_color_optical_frame", stamp=stamp))
            image = _color_image(t, hdr, scene.rgb(len(scans)), color, (replace or {}).get(len(scans)))
            messages.append((conn, rec, raw, scan, rec + int(offset * 1e9), image))
            scans.append(scan)
    if fmt == "ros1":
        with Writer(path) as writer:
            conns: dict = {}
            image_conn = None
            for conn, rec, raw, _, image_rec, (typ, image) in messages:
                if conn.id not in conns:
                    conns[conn.id] = _copy_connection(writer, conn)
                    image_conn = writer.add_connection(COLOR_TOPIC, typ, typestore=ts)
                writer.write(conns[conn.id], rec, raw)
                writer.write(image_conn, image_rec, ts.serialize_ros1(image, typ))
        return scans
    timed = []
    for conn, rec, _, scan, image_rec, (typ, image) in messages:
        s = scan.header.stamp
        hdr = t["std_msgs/msg/Header"](frame_id=scan.header.frame_id,
                                       stamp=t["builtin_interfaces/msg/Time"](sec=s.sec, nanosec=s.nanosec))
        fields = {f: getattr(scan, f) for f in ("angle_min", "angle_max", "angle_increment", "time_increment",
                                                 "scan_time", "range_min", "range_max", "ranges", "intensities")}
        ros2 = t["sensor_msgs/msg/LaserScan"](header=hdr, **fields)
        timed.append((rec, conn.topic, conn.msgtype, out.serialize_cdr(ros2, conn.msgtype)))
        timed.append((image_rec, COLOR_TOPIC, typ, out.serialize_cdr(image, typ)))
    write_messages(path, fmt, sorted(timed, key=lambda m: m[0]))
    return scans


def _copy_connection(writer, conn):  # noqa: ANN001, ANN202
    """A ROS 1 connection as the recorder wrote it: definition, md5sum, caller id, latching."""
    return writer.add_connection(conn.topic, conn.msgtype, msgdef=conn.msgdef.data, md5sum=conn.digest,
                                 callerid=conn.ext.callerid, latching=conn.ext.latching)


def real_scans_rig(path: Path, scans: list, scene: Scene) -> Path:
    """Write the rig file of a :func:`bag_around_real_scans` bag to ``path``: a camera of the
    scene's size (fx 40, fy 41, cx 31.5, cy 24 at 64x48, scaled with the width), the tf tree's
    laser-to-optical transform and the first scan's laser; returns ``path``."""
    from msdpn_core.calibration import LaserSpec, Rig, write_rig
    from msdpn_core.camera import PinholeCamera
    from msdpn_core.transform import RigidTransform

    first, s = scans[0], scene.width / 64
    cam = PinholeCamera(fx=40.0 * s, fy=41.0 * s, cx=(scene.width - 1) / 2, cy=scene.height / 2,
                        width=scene.width, height=scene.height)
    laser = LaserSpec(first.angle_min, first.angle_increment, len(first.ranges), first.range_min, first.range_max)
    write_rig(path, Rig(cam, RigidTransform.from_matrix(laser_to_optical()), laser))
    return path
