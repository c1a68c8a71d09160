"""ROS messages into numpy arrays and msdpn_core types, whichever ROS and client wrote them.

A message may come as ``rosbags`` deserialises it (from a ROS 1 or a ROS 2 bag) or as rospy
delivers it; the three ways they differ are handled here, so a message means the same to
``convert rosbag``, ``predict --bag`` and the node:

- ``uint8[]`` fields are numpy arrays (rosbags) or ``bytes`` (rospy);
- stamps are ``sec``/``nanosec`` (rosbags, either ROS) or ``secs``/``nsecs`` (rospy);
- CameraInfo's matrices are ROS 2's ``d k r p`` or ROS 1's ``D K R P`` (:data:`ROS1_NAMES`).

Every decoder raises a :class:`MessageError` (a :class:`SourceFormatError`) naming ``where``
(bag, topic, message) for a message it cannot use; its ``reason`` says why in a few words, by
which the node counts the frames it skips. No ROS import here.

Work is bounded before a pixel is decoded: an image's size is read first (an Image's fields, a
CompressedImage's PNG or JPEG header: :mod:`msdpn_data.image_header`), and an image of another
size than the one expected (the camera's), or of more than :data:`MAX_PIXELS`, is refused
(:class:`WrongImageSize`); a raw Image's ``height x step`` is checked against its data.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from msdpn_core.camera import PinholeCamera, size_text
from msdpn_core.errors import GeometryError
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform, rotation_from_quaternion

from msdpn_data.files import SourceFormatError
from msdpn_data.image_header import compressed_size

#: The message types read and written, as ``rosbags`` names them for either ROS.
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
IMAGE_TYPES = (IMAGE, COMPRESSED_IMAGE)
#: ROS 2's field names that ROS 1 spells otherwise (CameraInfo's matrices).
ROS1_NAMES = {"d": "D", "k": "K", "r": "R", "p": "P"}
#: Raw ``sensor_msgs/Image`` colour encodings -> channels (uint8), and depth encodings -> dtype.
COLOR_ENCODINGS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8UC1": 1, "8UC3": 3}
DEPTH_ENCODINGS = {"16UC1": np.uint16, "mono16": np.uint16, "32FC1": np.float32}
#: The most pixels an image may have (an 8192x8192 camera's), expected size or not: a 200 KB PNG
#: can declare 15000x15000, 675 MB decoded.
MAX_PIXELS = 8192 * 8192
#: Bytes before a ``compressedDepth`` PNG: image_transport's header (int32 format, float32 a, b).
DEPTH_HEADER = 12


class MessageError(SourceFormatError):
    """A message that cannot be used; :attr:`reason` says why in a few words."""

    reason = "bad message"


class UnsupportedEncoding(MessageError):
    """An Image in an encoding that is not decoded."""

    reason = "unsupported encoding"


class ShortImageData(MessageError):
    """An Image whose data is shorter than ``step x height`` (or whose ``step`` is too small)."""

    reason = "short image data"


class UndecodableImage(MessageError):
    """A CompressedImage that does not decode (or is neither PNG nor JPEG)."""

    reason = "undecodable image"


class WrongImageSize(MessageError):
    """An image of another size than expected, or of more than :data:`MAX_PIXELS`: not decoded."""

    reason = "image size"


def ros1_type(msgtype: str) -> str:
    """A type as ROS 1 names it: ``sensor_msgs/msg/Image`` -> ``sensor_msgs/Image``."""
    return msgtype.replace("/msg/", "/")


def ros1_names(fields: dict[str, Any]) -> dict[str, Any]:
    """``fields`` with ROS 2's names that ROS 1 spells otherwise renamed (``k`` -> ``K``)."""
    return {ROS1_NAMES.get(k, k): v for k, v in fields.items()}


def field(msg: Any, name: str) -> Any:
    """The field ``name`` (ROS 2's spelling) of ``msg``, spelt either way."""
    return getattr(msg, name) if hasattr(msg, name) else getattr(msg, ROS1_NAMES.get(name, name))


def stamp_ns(msg: Any) -> int:
    """``header.stamp`` in integer nanoseconds (0 when the publisher left it unset)."""
    s = msg.header.stamp
    if hasattr(s, "nanosec"):
        return int(s.sec) * 1_000_000_000 + int(s.nanosec)
    return int(s.secs) * 1_000_000_000 + int(s.nsecs)  # rospy's (genpy's) Time


def frame_id(msg: Any) -> str:
    """``header.frame_id`` without a ROS 1 leading ``/``."""
    return str(msg.header.frame_id).lstrip("/")


def _uint8(data: Any) -> np.ndarray:
    """A ``uint8[]`` field as a flat uint8 array, without a copy (rospy gives ``bytes``)."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        return np.frombuffer(data, dtype=np.uint8)
    return np.asarray(data, dtype=np.uint8)


def image_size(msg: Any, where: str) -> tuple[int, int]:
    """``(H, W)`` of an Image (its fields) or a CompressedImage (its PNG or JPEG header; that of
    a ``compressedDepth``'s PNG), without decoding a pixel.

    Raises:
        UndecodableImage: a CompressedImage that is neither PNG nor JPEG, or whose header is cut.
    """
    if hasattr(msg, "encoding"):
        return int(msg.height), int(msg.width)
    skip = DEPTH_HEADER if "compressedDepth" in str(msg.format) else 0
    size = compressed_size(_uint8(msg.data)[skip:])
    if size is None:
        raise UndecodableImage(where, f"CompressedImage (format {msg.format!r}) holds no PNG or JPEG header")
    return size


def check_size(got: tuple[int, int], size: tuple[int, int] | None, where: str) -> None:
    """An image of ``got`` ``(H, W)`` pixels must be of ``size`` (``None``: any) and of at most
    :data:`MAX_PIXELS`, else :class:`WrongImageSize`."""
    if size is not None and tuple(got) != tuple(size):
        raise WrongImageSize(where, f"image is {size_text(got)} but the camera is {size_text(size)} (HxW); "
                             f"not decoded")
    if got[0] * got[1] > MAX_PIXELS:
        raise WrongImageSize(where, f"image is {size_text(got)} (HxW), more than {MAX_PIXELS} pixels; not decoded")


def _pixels(msg: Any, dtype: np.dtype, channels: int, where: str) -> np.ndarray:
    """The ``(H, W, C)`` array of a raw Image, honouring ``step`` (row padding) and endianness;
    ``height x step`` is checked against the data before anything is copied."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    row = w * channels * dt.itemsize
    data = _uint8(msg.data)
    if h == 0 or w == 0 or step < row or data.size < h * step:
        raise ShortImageData(where, f"image {w}x{h} step {step} holds {data.size} bytes, "
                                f"expected {h * max(step, row)}")
    rows = data[: h * step].reshape(h, step)[:, :row]
    return np.ascontiguousarray(rows).view(dt).reshape(h, w, channels).astype(dt.newbyteorder("="))


def decode_color(msg: Any, where: str, size: tuple[int, int] | None = None) -> np.ndarray:
    """An Image or CompressedImage -> ``(H, W, 3)`` uint8 RGB (grey is replicated), of ``size``
    ``(H, W)`` if given (:func:`check_size`, before decoding)."""
    got = image_size(msg, where)
    check_size(got, size, where)
    if not hasattr(msg, "encoding"):
        img = _imdecode(msg, cv2.IMREAD_COLOR, where, got)
        return np.ascontiguousarray(img[:, :, ::-1])
    enc = str(msg.encoding)
    if enc not in COLOR_ENCODINGS:
        raise UnsupportedEncoding(where, f"colour encoding {enc!r} is not supported; expected one of "
                                f"{', '.join(COLOR_ENCODINGS)}")
    px = _pixels(msg, np.uint8, COLOR_ENCODINGS[enc], where)
    if px.shape[2] == 1:
        return np.repeat(px, 3, axis=2)
    if enc in ("bgr8", "bgra8", "8UC3"):  # 8UC3 is what cv_bridge writes for OpenCV's BGR
        return np.ascontiguousarray(px[:, :, 2::-1])
    return np.ascontiguousarray(px[:, :, :3])


def decode_depth(msg: Any, where: str, size: tuple[int, int] | None = None) -> np.ndarray:
    """A depth Image (16UC1 millimetres, 32FC1 metres) or a ``compressedDepth`` CompressedImage
    -> ``(H, W)`` float32 metres, 0 = no value (NaN, inf and 0 of the driver), of ``size``
    ``(H, W)`` if given (:func:`check_size`, before decoding)."""
    if hasattr(msg, "format") and "compressedDepth" not in str(msg.format):
        raise SourceFormatError(where, f"CompressedImage format {msg.format!r} is not a depth format; "
                                f"expected '16UC1; compressedDepth' or a raw 16UC1/32FC1 Image")
    got = image_size(msg, where)
    check_size(got, size, where)
    if not hasattr(msg, "encoding"):
        depth = _decode_compressed_depth(msg, where, got)
    else:
        enc = str(msg.encoding)
        if enc not in DEPTH_ENCODINGS:
            raise UnsupportedEncoding(where, f"depth encoding {enc!r} is not supported; expected 16UC1 "
                                    f"(millimetres) or 32FC1 (metres)")
        px = _pixels(msg, DEPTH_ENCODINGS[enc], 1, where)[:, :, 0]
        depth = px.astype(np.float32) / np.float32(1000.0) if px.dtype == np.uint16 else px
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, np.float32(0.0))
    return depth.astype(np.float32, copy=False)


def _imdecode(msg: Any, flags: int, where: str, declared: tuple[int, int], skip: int = 0) -> np.ndarray:
    """The image of a CompressedImage whose ``declared`` size (its header's) :func:`check_size`
    passed; one that decodes to another size (a JPEG rotated by its EXIF) is refused too."""
    img = cv2.imdecode(_uint8(msg.data)[skip:], flags)
    if img is None:
        raise UndecodableImage(where, f"CompressedImage (format {msg.format!r}) cannot be decoded")
    if img.shape[:2] != declared:
        raise UndecodableImage(where, f"CompressedImage (format {msg.format!r}) decodes to "
                               f"{size_text(img.shape[:2])}, not the {size_text(declared)} of its header")
    return img


def _decode_compressed_depth(msg: Any, where: str, declared: tuple[int, int]) -> np.ndarray:
    """image_transport's ``compressedDepth``: a 12-byte header (int32 format, float32 depthQuant
    a, b) then a PNG: 16UC1 holds millimetres; 32FC1 holds ``a / (d - b)`` quantised inverse depth."""
    fmt = str(msg.format)
    raw = _imdecode(msg, cv2.IMREAD_UNCHANGED, where, declared, skip=DEPTH_HEADER)
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise SourceFormatError(where, f"compressedDepth PNG is {raw.dtype} with {raw.ndim} dims, "
                                f"expected 16-bit single channel")
    if fmt.startswith("32FC1"):
        a, b = np.frombuffer(_uint8(msg.data)[4:12].tobytes(), "<f4")
        with np.errstate(divide="ignore"):
            return np.where(raw > 0, a / (raw.astype(np.float32) - b), 0.0).astype(np.float32)
    return raw.astype(np.float32) / np.float32(1000.0)


def decode_scan(msg: Any, where: str) -> LaserScan:
    """A ``sensor_msgs/LaserScan`` -> :class:`LaserScan` (ranges metres; intensities dropped)."""
    ranges = np.asarray(msg.ranges, dtype=np.float32)
    try:
        return LaserScan(ranges, float(msg.angle_min), float(msg.angle_increment),
                         float(msg.range_min), float(msg.range_max))
    except GeometryError as exc:
        raise MessageError(where, f"LaserScan: {exc}") from None


def decode_camera_info(msg: Any, where: str) -> tuple[PinholeCamera, np.ndarray, str]:
    """A ``sensor_msgs/CameraInfo`` -> (intrinsics from ``K`` and the size, ``D``, model name)."""
    w, h = int(msg.width), int(msg.height)
    k = np.asarray(field(msg, "k"), dtype=np.float64).reshape(3, 3)
    d = np.asarray(field(msg, "d"), dtype=np.float64).reshape(-1)
    if w <= 0 or h <= 0 or not np.any(k):
        raise SourceFormatError(where, f"CameraInfo is uncalibrated (size {w}x{h}, K all zero: "
                                f"{not np.any(k)}); calibrate the camera or give --rig")
    try:
        cam = PinholeCamera.from_matrix(k, w, h)
    except GeometryError as exc:
        raise SourceFormatError(where, f"CameraInfo K: {exc}") from None
    return cam, d, str(msg.distortion_model)


def decode_transform(stamped: Any) -> tuple[str, str, RigidTransform]:
    """A ``geometry_msgs/TransformStamped`` -> ``(parent, child, T_parent_child)``, where
    ``T_parent_child`` maps child-frame points into the parent frame (what tf publishes)."""
    t, q = stamped.transform.translation, stamped.transform.rotation
    rot = rotation_from_quaternion([q.x, q.y, q.z, q.w])
    return frame_id(stamped), str(stamped.child_frame_id).lstrip("/"), RigidTransform(rot, [t.x, t.y, t.z])


def decode_transforms(msg: Any) -> list[tuple[str, str, RigidTransform]]:
    """A ``tf2_msgs/TFMessage`` -> :func:`decode_transform` of each of its transforms."""
    return [decode_transform(ts) for ts in msg.transforms]
