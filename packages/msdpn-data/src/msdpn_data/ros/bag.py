"""Reading a recording: ROS 1 ``.bag`` files, ROS 2 sqlite3 or mcap folders and bare ``.mcap``
files, with ``rosbags``; what ``msdpn-data convert rosbag`` and ``msdpn-bench predict --bag``
both read bags with.

A first pass (:func:`index_bag`) indexes the chosen topics (header stamps, scan lengths, the
first CameraInfo, ``/tf_static``); :func:`plan_bag` checks it, takes the rig from it
(:func:`bag_geometry`, with :mod:`msdpn_data.ros.rig`'s rules) and time-matches colour to depth
and to scans. :func:`pair_frames` says which messages each image needs, or why it is skipped,
and :func:`read_pairs` streams them in a second pass (:class:`BagStream`), so a bag of any
length is read in bounded memory. A bag given as a tuple of files is one recording split over
them (``rosbag record --split``), read as one time-ordered stream. An MCAP cut off mid-write
is read up to its last complete chunk (:mod:`msdpn_data.ros.cut_mcap`). See
docs/datasets/rosbag.md for every choice.
"""

from __future__ import annotations

import contextlib
import sqlite3
import struct
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.calibration import read_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import CalibrationError, GeometryError, MsdpnError
from msdpn_core.transform import RigidTransform

from msdpn_data.converters.jobs import SkipFrame, SourceFrame
from msdpn_data.converters.matching import match_nearest
from msdpn_data.files import (
    EmptyScanError,
    MissingSourceError,
    SourceFileError,
    TruncatedFileError,
)
from msdpn_data.ros import messages as rm
from msdpn_data.ros import rig as rr
from msdpn_data.ros import timing as rt
from msdpn_data.ros.cut_mcap import CutMcapReader, cut_files
from msdpn_data.ros.topics import camera_info_beside, transported

#: Topic names of common rigs; explicit flags override them. A colour or depth topic is found
#: raw or as its image_transport child (:func:`msdpn_data.ros.topics.transported`).
REALSENSE_HOKUYO = {
    "image_topic": "/camera/color/image_raw",
    "depth_topic": "/camera/aligned_depth_to_color/image_raw",
    "camera_info_topic": "/camera/color/camera_info",
    "scan_topic": "/scan",
}
PRESETS = {"realsense-hokuyo": REALSENSE_HOKUYO, "kaist": REALSENSE_HOKUYO}

TF_STATIC = "/tf_static"

OLD_FORMAT_HELP = (
    "rewrite it as a V2.0 bag with ROS 1's rosbag tools: `rosbag reindex BAG` (rebuilds the "
    "index, keeps BAG.orig.bag) or `rosbag filter BAG NEW.bag True` (writes a fresh V2.0 bag), "
    "then convert the result"
)


class RosbagError(SourceFileError):
    """A bag cannot be read, or lacks what the conversion needs."""


@dataclass(frozen=True)
class RosbagOptions:
    """How a recording is read (topics, rig, frames, pairing tolerances, clock, the ground
    truth's valid range) and, for a conversion, its frames' split; a conversion's become the
    store's ``options``. Tolerances are seconds (:mod:`msdpn_data.ros.timing` says why 12.5 ms);
    ``depth_tolerance`` ``None``: the same as ``tolerance``."""

    image_topic: str | None = None
    depth_topic: str | None = None
    scan_topic: str | None = None
    camera_info_topic: str | None = None
    rig: Path | None = None
    camera_frame: str | None = None
    laser_frame: str | None = None
    base_frame: str = "base_link"
    tolerance: float = 0.0125
    depth_tolerance: float | None = None
    clock: str = "header"
    split: str = "train"
    depth_range: tuple[float, float] = (0.1, 10.0)

    def with_preset(self, name: str | None) -> RosbagOptions:
        """Fill the topics not given from preset ``name``."""
        if name is None:
            return self
        return self.replace(**{k: getattr(self, k) or v for k, v in PRESETS[name].items()})

    @property
    def depth_tol(self) -> float:
        return self.tolerance if self.depth_tolerance is None else self.depth_tolerance

    def replace(self, **changes: Any) -> RosbagOptions:
        """These options with ``changes``."""
        return RosbagOptions(**{**self.__dict__, **changes})

    def as_options(self) -> dict[str, object]:
        d = {k: (str(v) if isinstance(v, Path) else v) for k, v in self.__dict__.items()}
        d["depth_range"] = list(self.depth_range)
        d["depth_tolerance"] = self.depth_tol
        return d


# --- opening a bag, with errors that say what to do -----------------------------------------------
#: A bag: one path, or the files of one recording split over several (ROS 1 ``.bag`` files).
BagSource = Path | tuple[Path, ...]


def bag_path(path: Path) -> Path:
    """The path rosbags opens: a ``.bag`` file, a ROS 2 bag folder (a ``.db3`` / ``.mcap`` file
    inside one is accepted for its folder), or a bare ``.mcap`` file (as Foxglove and
    ``ros2 bag record -s mcap`` write them, without ``metadata.yaml``)."""
    path = Path(path)
    if not path.exists():
        raise MissingSourceError(path, "bag not found")
    if path.is_file() and path.suffix in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return path.parent
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise MissingSourceError(path / "metadata.yaml", "not found: a ROS 2 bag is the folder that "
                                 "`ros2 bag record` writes, holding metadata.yaml")
    if path.is_file() and path.suffix not in (".bag", ".mcap"):
        raise RosbagError(path, "not a ROS bag: expected a ROS 1 .bag file, a ROS 2 bag folder or an "
                          ".mcap file")
    return path


def bag_files(bag: BagSource) -> tuple[Path, ...]:
    """The paths of ``bag``, each checked by :func:`bag_path`; several must all be ROS 1 bags
    (a ROS 2 recording split over files is one folder already)."""
    files = tuple(bag_path(Path(p)) for p in ((bag,) if isinstance(bag, (str, Path)) else bag))
    if not files:
        raise RosbagError("--bag", "no bag given")
    if len(files) > 1:
        other = next((p for p in files if p.suffix != ".bag"), None)
        if other is not None:
            raise RosbagError(other, "a recording split over several files is read from ROS 1 .bag "
                              "files; a ROS 2 recording is one bag folder (or one .mcap file)")
        if len(set(files)) < len(files):
            raise RosbagError(next(p for p in files if files.count(p) > 1), "given twice")
    return files


def _describe(path: Path, exc: BaseException) -> MsdpnError:
    """Turn what rosbags (or sqlite, or a short read) raised into one line that says what to do."""
    text = " ".join(str(a) for a in exc.args) or type(exc).__name__
    if path.is_file() and path.suffix != ".mcap":  # a ROS 1 bag
        with open(path, "rb") as f:
            magic = f.readline(32)
        if magic.startswith(b"#ROSRECORD V1.2"):
            return RosbagError(path, f"bag format V1.2 (ROS before 2010), which rosbags cannot read: {OLD_FORMAT_HELP}")
        if isinstance(exc, AssertionError):
            return RosbagError(path, f"rosbags cannot parse this bag's index (an early V2.0 index layout): "
                               f"{OLD_FORMAT_HELP}")
        if "not indexed" in text or "damaged" in text or "index" in text.lower():
            return TruncatedFileError(path, f"the bag's index is missing or cut short ({text.rstrip('.')}): "
                                      f"a recording that was killed or a copy that stopped early; "
                                      f"`rosbag reindex BAG` with ROS 1 tools rebuilds it")
        if "magic" in text:
            return RosbagError(path, f"not a ROS 1 bag ({text.rstrip('.')}); expected '#ROSBAG V2.0'")
    low = text.lower()
    if isinstance(exc, (sqlite3.DatabaseError, EOFError)) or any(
        w in low for w in ("truncat", "unexpected end", "end magic", "malformed", "not a database")
    ):
        return TruncatedFileError(path, f"a storage file of the bag is cut short or damaged ({text.rstrip('.')}): "
                                  f"a recording that was killed or a copy that stopped early; re-copy it, "
                                  f"or rebuild it with `ros2 bag reindex` (sqlite3) / `mcap recover` (mcap)")
    return RosbagError(path, f"cannot read the bag: {text}")


@contextlib.contextmanager
def bag_errors(path: Path) -> Iterator[None]:
    """Re-raise reading errors of the bag at ``path`` as one-line :class:`MsdpnError` s."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error

    try:
        yield
    except MsdpnError:
        raise
    except (AnyReaderError, Reader1Error, Reader2Error, AssertionError, sqlite3.DatabaseError, EOFError,
            struct.error, ValueError, KeyError, IndexError, OSError) as exc:  # what rosbags raises on bad bytes
        if isinstance(exc, (FileNotFoundError, PermissionError)):
            raise
        raise _describe(path, exc) from exc


def open_reader(bag: BagSource) -> Any:
    """An opened ``rosbags.highlevel.AnyReader`` of one bag (or of the files of one recording,
    merged in time order); the caller closes it.

    ROS 2 bags before Iron store no message definitions; their messages are read with rosbags'
    latest ROS 2 types, which are the same as older distributions' for the messages used here.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    files = (bag,) if isinstance(bag, Path) else bag
    if len(files) > 1:  # open each alone first, so that an error names the file it is in
        for path in files:
            open_reader(path).close()
    cut = cut_files(files[0]) if len(files) == 1 else None
    with bag_errors(files[0]):
        reader = CutMcapReader(cut) if cut else AnyReader(list(files), default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    return reader


def _cut_line(path: Path, reader: CutMcapReader, strict: bool) -> str:
    """The one line saying that the MCAP at ``path`` was cut off and how many of its messages
    were read; with ``strict``, or when no chunk of it is complete, the error that refuses it."""
    n = reader.message_count
    if strict or not n:
        kept = (f"--strict refuses it; without --strict its {n} complete messages are read"
                if n else "no chunk of it is complete")
        raise TruncatedFileError(path, f"a storage file of the bag is cut short or damaged (no MCAP summary or "
                                 f"footer: a recording that stopped mid-write, or a copy that stopped early); "
                                 f"{kept}; re-copy it, or rebuild it with `mcap recover`")
    return f"{path}: cut off mid-write (no MCAP summary or footer): read its {n} complete messages, up to its last complete chunk"


def bag_name(path: Path) -> str:
    """A bag's name: the file's stem or the ROS 2 folder's name."""
    p = bag_path(path)
    return p.stem if p.is_file() else p.name


def _first(bag: BagSource) -> Path:
    """The path messages about ``bag`` name: the bag, or the first file of a split recording."""
    return bag if isinstance(bag, Path) else bag[0]


# --- pass 1: the index ----------------------------------------------------------------------------
@dataclass
class TopicIndex:
    """What pass 1 learns of one topic: per message its header stamp and record time (ns) and,
    for scans, the beam count."""

    topic: str
    msgtype: str = ""
    header: list[int] = field(default_factory=list)
    record: list[int] = field(default_factory=list)
    beams: list[int] = field(default_factory=list)
    frame_id: str = ""
    first: Any = None  # the first decoded message

    def timed(self) -> rt.StreamTimes:
        """Its messages' times, on either clock."""
        return rt.StreamTimes(self.topic, np.asarray(self.header, np.int64), np.asarray(self.record, np.int64))


@dataclass
class BagIndex:
    path: Path  # the bag (the first file of a split recording), named in messages
    topics: dict[str, str]  # every topic of the bag -> message type
    streams: dict[str, TopicIndex]  # role ("image", "depth", "scan") -> index
    camera_info: Any = None
    transforms: list[tuple[str, str, RigidTransform]] = field(default_factory=list)
    cut: str | None = None  # the line saying the recording was cut off, and how much was read
    notes: list[str] = field(default_factory=list)  # which transport of a topic was taken


def _types(types: tuple[str, ...]) -> str:
    return " or ".join(rm.ros1_type(t) for t in types)


def _listing(topics: dict[str, str], types: tuple[str, ...]) -> str:
    """The topics of ``types``, each with its type: ``/a (sensor_msgs/CompressedImage), ...``."""
    return ", ".join(f"{t} ({rm.ros1_type(m)})" for t, m in sorted(topics.items()) if m in types) or "none"


def _require_topic(path: Path, topics: dict[str, str], topic: str | None, types: tuple[str, ...],
                   flag: str, role: str = "") -> tuple[str, str | None]:
    """The topic of a role: the flag's or preset's (raw or its image_transport child), or the
    bag's only one of ``types``; and the note saying which transport was taken, if any."""
    if topic is None:
        found = sorted(t for t, m in topics.items() if m in types)
        if len(found) == 1:
            return found[0], None
        raise RosbagError(path, f"give {flag} (topics of type {_types(types)}: {_listing(topics, types)})")
    topic, note = transported(topic, role, topics)
    if topic not in topics:
        raise RosbagError(path, f"topic {topic} is not in the bag ({flag}); topics of type {_types(types)}: "
                          f"{_listing(topics, types)}")
    if topics[topic] not in types:
        raise RosbagError(path, f"topic {topic} is {rm.ros1_type(topics[topic])}, expected {_types(types)} ({flag})")
    return topic, note


def index_bag(bag: BagSource, opts: RosbagOptions, *, strict: bool = False) -> tuple[BagIndex, RosbagOptions]:
    """Pass 1 over the chosen topics; returns the index and the options with topics resolved.
    An MCAP cut off mid-write is read up to its last complete chunk (``strict``: refused)."""
    reader = open_reader(bag)
    path = _first(bag)
    try:
        cut = _cut_line(path, reader, strict) if isinstance(reader, CutMcapReader) else None
        with bag_errors(path):
            if not reader.message_count:
                raise RosbagError(path, "the bag holds no messages: an empty recording (was "
                                  "`rosbag record` / `ros2 bag record` given topics that nothing "
                                  "published?)")
            topics = {name: info.msgtype or "" for name, info in reader.topics.items()}
            image, image_note = _require_topic(path, topics, opts.image_topic, rm.IMAGE_TYPES, "--image-topic",
                                               "image")
            scan, _ = _require_topic(path, topics, opts.scan_topic, (rm.LASER_SCAN,), "--scan-topic")
            depth, depth_note = (_require_topic(path, topics, opts.depth_topic, rm.IMAGE_TYPES, "--depth-topic",
                                                "depth") if opts.depth_topic else (None, None))
            info = opts.camera_info_topic
            if info is None:  # beside the base topic, as image_transport publishes it
                sibling = camera_info_beside(image)
                info = sibling if topics.get(sibling) == rm.CAMERA_INFO else None
            elif topics.get(info) != rm.CAMERA_INFO:
                if opts.rig is None:
                    found = ", ".join(sorted(t for t, m in topics.items() if m == rm.CAMERA_INFO)) or "none"
                    raise CalibrationError(path, f"no camera intrinsics: {info} is not a CameraInfo topic "
                                           f"of the bag (CameraInfo topics: {found}); give "
                                           f"--camera-info-topic or --rig")
                info = None
            resolved = opts.replace(image_topic=image, scan_topic=scan, depth_topic=depth, camera_info_topic=info)
            roles = {image: "image", scan: "scan", **({depth: "depth"} if depth else {})}
            if depth == image:
                raise RosbagError(path, f"--image-topic and --depth-topic are both {image}")
            idx = BagIndex(path, topics, {r: TopicIndex(t, topics[t]) for t, r in roles.items()}, cut=cut,
                           notes=[n for n in (image_note, depth_note) if n])
            wanted = set(roles) | ({info} if info else set()) | {TF_STATIC}
            conns = [c for c in reader.connections if c.topic in wanted]
            for conn, t_bag, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                if conn.topic == TF_STATIC:
                    idx.transforms += _transforms(path, msg)
                elif conn.topic == info:
                    idx.camera_info = idx.camera_info or msg
                else:
                    s = idx.streams[roles[conn.topic]]
                    s.header.append(rm.stamp_ns(msg))
                    s.record.append(t_bag)
                    if s.first is None:
                        s.first, s.frame_id = msg, rm.frame_id(msg)
                    if conn.topic == scan:
                        s.beams.append(len(msg.ranges))
    finally:
        with contextlib.suppress(Exception):
            reader.close()
    return idx, resolved


def _transforms(path: Path, msg: Any) -> list[tuple[str, str, RigidTransform]]:
    try:
        return rm.decode_transforms(msg)
    except GeometryError as exc:
        raise CalibrationError(path, f"bad transform: {exc}", key=TF_STATIC) from None


# --- extrinsics from /tf_static ---------------------------------------------------------------------
def tf_chain(edges: list[tuple[str, str, RigidTransform]], source: str, target: str,
             where: object) -> RigidTransform:
    """``T_target_source``: maps ``source``-frame points into ``target``, composed along the
    tf tree (each edge ``(parent, child, T_parent_child)`` usable both ways)."""
    graph: dict[str, list[tuple[str, RigidTransform]]] = {}
    for parent, child, t in edges:
        graph.setdefault(child, []).append((parent, t))  # child -> parent: T_parent_child
        graph.setdefault(parent, []).append((child, t.inverse()))
    for name, flag in ((source, "--laser-frame"), (target, "--camera-frame")):
        if name not in graph:
            known = ", ".join(sorted(graph)) or "none"
            raise CalibrationError(where, f"frame {name!r} is not in {TF_STATIC} (frames: {known}); give "
                                   f"{flag} or --rig", key=TF_STATIC)
    # breadth first from source; best[f] = T_f_source
    best = {source: RigidTransform.identity()}
    queue = deque([source])
    while queue:
        f = queue.popleft()
        for g, t_g_f in graph[f]:
            if g not in best:
                best[g] = t_g_f @ best[f]
                queue.append(g)
    if target not in best:
        raise CalibrationError(where, f"no chain of {TF_STATIC} transforms joins {source!r} and "
                               f"{target!r}; give --rig", key=TF_STATIC)
    return best[target]


# --- the frames: pass 2 ---------------------------------------------------------------------------
class BagStream:
    """Pass 2: the chosen messages of one bag in bag order, buffered until the frame needing them.

    ``last_use[(topic, n)]`` is the last frame that needs the ``n``-th message of ``topic``; a
    message no later frame needs is dropped, so memory stays bounded by the timing window.
    """

    def __init__(self, path: BagSource, topics: list[str], last_use: dict[tuple[str, int], int]) -> None:
        self.path, self.topics, self.last_use = path, topics, last_use
        self.reader: Any = None
        self.messages: Iterator[tuple[Any, int, bytes]] | None = None
        self.counts = dict.fromkeys(topics, 0)
        self.buffer: dict[tuple[str, int], Any] = {}

    def fetch(self, frame: int, wanted: list[tuple[str, int]]) -> list[Any]:
        """The decoded messages ``wanted`` by ``frame`` (frames come in increasing order)."""
        if self.reader is None:
            self.reader = open_reader(self.path)
            conns = [c for c in self.reader.connections if c.topic in self.topics]
            self.messages = self.reader.messages(connections=conns)
        self.buffer = {k: v for k, v in self.buffer.items() if self.last_use[k] >= frame}
        with bag_errors(_first(self.path)):
            while any(w not in self.buffer for w in wanted):
                item = next(self.messages, None)  # type: ignore[arg-type]
                if item is None:
                    raise RosbagError(_first(self.path), "ended before the messages the index found: was the bag "
                                      "changed during the conversion?")
                conn, _, raw = item
                key = (conn.topic, self.counts[conn.topic])
                self.counts[conn.topic] += 1
                if self.last_use.get(key, -1) >= frame:
                    self.buffer[key] = self.reader.deserialize(raw, conn.msgtype)
        out = [self.buffer[w] for w in wanted]
        if frame >= max(self.last_use.values()):  # the bag's last frame: free the file now
            self.close()
        return out

    def close(self) -> None:
        if self.reader is not None:
            with contextlib.suppress(Exception):
                self.reader.close()
            self.reader, self.messages, self.buffer = None, None, {}


@dataclass(frozen=True)
class BagGeometry:
    """A recording's rig: the camera, the laser-to-camera transform and gravity (``(3,)`` down
    in the laser frame), with notes for the user and what the store records of where each came
    from."""

    camera: PinholeCamera
    laser_to_camera: RigidTransform
    gravity: tuple[float, float, float]
    notes: list[str]
    provenance: dict[str, Any]


def bag_geometry(idx: BagIndex, opts: RosbagOptions) -> BagGeometry:
    """Intrinsics (rig, else CameraInfo) and extrinsics (rig, else /tf_static), checked against
    the first image's size (read from its header: :func:`~msdpn_data.ros.messages.image_size`)
    and the scans (:mod:`msdpn_data.ros.rig`)."""
    path, image, scan = idx.path, idx.streams["image"], idx.streams["scan"]
    notes: list[str] = []
    prov: dict[str, Any] = {}
    size = _first_size(image, path)
    images = f"{image.topic} images"
    rig = read_rig(opts.rig) if opts.rig is not None else None
    if rig is not None:
        rr.check_rig_file(rig, opts.rig, size, scan.beams[0], f"{images} in {path.name}",  # type: ignore[arg-type]
                          f"{scan.topic} scans in {path.name}")
        camera, prov["intrinsics"] = rig.camera, str(opts.rig)
    elif idx.camera_info is not None:
        prov["intrinsics"] = f"{opts.camera_info_topic} (K)"
        camera, prov["distortion"], note = rr.camera_from_info(idx.camera_info, str(opts.camera_info_topic), size,
                                                               images, where=f"{path} [{opts.camera_info_topic}]")
        notes += [f"{path.name}: {note}"] if note else []
    else:
        raise CalibrationError(path, f"no camera intrinsics: no CameraInfo topic "
                               f"{opts.camera_info_topic or camera_info_beside(image.topic)} (beside "
                               f"{image.topic}, as image_transport names it); give --camera-info-topic or --rig")
    if "depth" in idx.streams:
        d = idx.streams["depth"]
        dh, dw = _first_size(d, path)
        h, w = size
        if (dw, dh) != (w, h):
            raise CalibrationError(f"{path} [{d.topic}]", f"depth images are {dw}x{dh}, colour images are "
                                   f"{w}x{h}: use depth aligned to the colour camera "
                                   f"(RealSense: align_depth, /camera/aligned_depth_to_color/image_raw)")
    cam_frame = opts.camera_frame or image.frame_id
    laser_frame = opts.laser_frame or scan.frame_id
    if rig is not None:
        l2c, gravity = rig.laser_to_camera, tuple(float(x) for x in rig.gravity)
        prov["extrinsics"] = str(opts.rig)
    else:
        if not idx.transforms:
            raise CalibrationError(path, f"no {TF_STATIC} messages: give --rig RIG.yaml with the "
                                   f"laser-to-camera transform")
        l2c = tf_chain(idx.transforms, laser_frame, cam_frame, path)
        prov["extrinsics"] = f"{TF_STATIC}: {laser_frame} -> {cam_frame}"
        base = None
        if opts.base_frame in {f for e in idx.transforms for f in e[:2]}:
            base = tf_chain(idx.transforms, opts.base_frame, laser_frame, path)
            prov["gravity"] = f"-z of {opts.base_frame}"
        gravity = rr.gravity_from_base(base)
    note = rr.optical_frame_note(l2c, cam_frame)
    notes += [f"{path.name}: {note}"] if note else []
    prov |= {"camera_frame": cam_frame, "laser_frame": laser_frame}
    return BagGeometry(camera, l2c, gravity, notes, prov)  # type: ignore[arg-type]


def _first_size(stream: TopicIndex, path: Path) -> tuple[int, int]:
    """``(H, W)`` of a stream's first image, at most :data:`~msdpn_data.ros.messages.MAX_PIXELS`."""
    where = f"{path} [{stream.topic}]"
    size = rm.image_size(stream.first, where)
    rm.check_size(size, None, where)
    return size



def _match(where: Path, name: str, image: rt.StreamTimes, reference: rt.StreamTimes, what: str, clock: str,
           tolerance: float, flag: str, fx: float) -> tuple[np.ndarray, list[str]]:
    """Each image's nearest ``what`` within ``tolerance`` (-1: none), and the summary's lines on
    it: the offsets and, if images are left out, the tolerance that pairs them. No image paired
    is an error naming the clocks' offset (:func:`msdpn_data.ros.timing.unpaired_line`)."""
    t_img, t_ref = image.times(clock), reference.times(clock)
    picked = match_nearest(t_img, t_ref, tolerance)
    if not (picked >= 0).any():
        raise RosbagError(where, rt.unpaired_line(image, reference, what, clock, tolerance, flag))
    offsets = rt.nearest_offsets(t_img, t_ref)
    left_out = rt.skipped_line(name, what, offsets, tolerance, flag, reference.period_s(clock), fx)
    line = rt.offsets_line(name, what.split()[0], offsets, tolerance, flag)  # "image-to-depth", not "... image"
    return picked, [line, *([left_out] if left_out else [])]


@dataclass(frozen=True)
class BagPlan:
    """What indexing a bag decided, all a conversion worker needs to open its job again
    without a second pass over the bag (the index pass deserializes every image): picklable.

    Attributes:
        path, name: the bag (or the files of a split recording) and its sequence name; opts:
            the options with the topics resolved.
        geometry: the camera and the laser-to-camera transform.
        times: each image's timestamp, ns; ``scan_i``, ``depth_i``: the scan and depth message
            matched to each image (-1: none within the tolerance; ``depth_i`` None without depth).
        beams: the beams of each scan message.
        provenance: what the store records of the conversion.
        cut: the line saying that the recording was cut off mid-write and how many of its
            messages were read (``None``: it was not).
    """

    path: BagSource
    name: str
    opts: RosbagOptions
    geometry: BagGeometry
    times: list[int]
    scan_i: np.ndarray
    depth_i: np.ndarray | None
    beams: list[int]
    provenance: dict[str, Any]
    cut: str | None = None

    @property
    def where(self) -> Path:
        """The path messages name: the bag, or the first file of a split recording."""
        return _first(self.path)


def plan_bag(path: BagSource, opts: RosbagOptions, name: str, *, strict: bool = False) -> tuple[BagPlan, list[str]]:
    """Index the bag at ``path``, check it and match every image with a scan (and a depth
    image); returns the plan and notes for the user (first, where the recording was cut off,
    the line saying so). ``strict`` refuses a cut recording."""
    idx, opts = index_bag(path, opts, strict=strict)
    where = idx.path
    image, scan = idx.streams["image"], idx.streams["scan"]
    for s in idx.streams.values():
        if not s.record and s is not scan:
            raise RosbagError(where, f"topic {s.topic} has no messages")
    if not scan.record or not any(scan.beams):
        raise EmptyScanError(f"{where} [{scan.topic}]", "no scan with any beam: the laser topic is empty")
    geo = bag_geometry(idx, opts)
    notes = [idx.cut] * (idx.cut is not None) + [f"{name}: {n}" for n in idx.notes] + list(geo.notes)
    clock, fx = opts.clock, geo.camera.fx
    timed = {role: s.timed() for role, s in idx.streams.items()}
    notes.append(rt.rates_line(name, list(timed.values()), clock))
    scan_i, lines = _match(where, name, timed["image"], timed["scan"], "scan", clock, opts.tolerance,
                           "--tolerance-ms", fx)
    notes += lines
    depth = idx.streams.get("depth")
    depth_i = None
    if depth is not None:
        depth_i, lines = _match(where, name, timed["image"], timed["depth"], "depth image", clock, opts.depth_tol,
                                "--depth-tolerance-ms", fx)
        notes += lines
    sources = [str(p) for p in ((path,) if isinstance(path, Path) else path)]
    prov = {"dataset": "rosbag", "sources": sources, "image_topic": image.topic,
            "depth_topic": depth.topic if depth else None, "scan_topic": scan.topic,
            "camera_info_topic": opts.camera_info_topic, "clock": clock, **geo.provenance}
    times = timed["image"].ns(clock).tolist()
    return BagPlan(path, name, opts, geo, times, scan_i, depth_i, list(scan.beams), prov, idx.cut), notes


@dataclass(frozen=True)
class BagPair:
    """One image of a planned bag and the messages paired with it.

    Attributes:
        index: the image's number among the bag's images (0 first).
        key: its store key, the stamp in ns (with ``-index`` for a duplicate stamp).
        time_ns: its timestamp.
        skip_reason: why the image cannot make a frame (``None``: it can).
        wanted: ``(topic, message number)`` of the image, its scan and its depth image (if any).
    """

    index: int
    key: str
    time_ns: int
    skip_reason: str | None = None
    wanted: tuple[tuple[str, int], ...] = ()


@dataclass(frozen=True)
class BagPairing:
    """Every image of a planned bag, paired or skipped, and when each message is last needed.

    Attributes:
        pairs: one per image, in bag order.
        topics: the topics a frame reads (image, scan, depth).
        last_use: ``(topic, message number)`` -> the last image index that needs it.
    """

    pairs: list[BagPair]
    topics: list[str]
    last_use: dict[tuple[str, int], int]

    def stream(self, plan: BagPlan) -> BagStream:
        """A second pass over ``plan``'s bag that reads these pairs' messages."""
        return BagStream(plan.path, self.topics, self.last_use)


def pair_frames(plan: BagPlan) -> BagPairing:
    """Pair every image of ``plan`` with its scan (and depth image), or give the reason it
    cannot be: a duplicate stamp, no scan (or depth) within the tolerance, an empty scan."""
    opts, scan_i, depth_i = plan.opts, plan.scan_i, plan.depth_i
    image_topic, scan_topic, depth_topic = opts.image_topic, opts.scan_topic, opts.depth_topic
    last_use: dict[tuple[str, int], int] = {}
    pairs: list[BagPair] = []
    seen: set[int] = set()
    for i, t in enumerate(plan.times):
        key = f"{t:019d}"
        reason = None
        if t in seen:
            key, reason = f"{key}-{i}", "duplicate image timestamp"
        elif scan_i[i] < 0:
            reason = f"no scan within {opts.tolerance * 1e3:g} ms"
        elif depth_i is not None and depth_i[i] < 0:
            reason = f"no depth image within {opts.depth_tol * 1e3:g} ms"
        elif plan.beams[scan_i[i]] == 0:
            reason = "scan message has no beams"
        seen.add(t)
        if reason is not None:
            pairs.append(BagPair(i, key, t, reason))
            continue
        wanted = [(image_topic, i), (scan_topic, int(scan_i[i]))]
        if depth_i is not None:
            wanted.append((depth_topic, int(depth_i[i])))
        for w in wanted:
            last_use[w] = max(last_use.get(w, -1), i)
        pairs.append(BagPair(i, key, t, None, tuple(wanted)))  # type: ignore[arg-type]
    topics = [image_topic, scan_topic] + ([depth_topic] if depth_i is not None else [])
    return BagPairing(pairs, topics, last_use)  # type: ignore[arg-type]


def read_pairs(plan: BagPlan, pairing: BagPairing | None = None) -> Iterator[tuple[BagPair, list[Any]]]:
    """The paired images of ``plan`` with their deserialised messages (image, scan, depth), in
    one streaming pass: a message is dropped once no later image needs it."""
    pairing = pairing or pair_frames(plan)
    stream = pairing.stream(plan)
    try:
        for pair in pairing.pairs:
            if pair.skip_reason is None:
                yield pair, stream.fetch(pair.index, list(pair.wanted))
    finally:
        stream.close()


def decode_pair(plan: BagPlan, pair: BagPair, msgs: list[Any]) -> SourceFrame:
    """The frame of a paired image: its colour image, scan and depth (zeros without a depth
    topic, and outside ``opts.depth_range``).

    Raises:
        SkipFrame: the image or the depth image is not of the plan's camera size, which its
            header says before it is decoded (:class:`~msdpn_data.ros.messages.WrongImageSize`).
    """
    camera, opts, path = plan.geometry.camera, plan.opts, plan.where
    wanted = pair.wanted
    try:
        rgb = rm.decode_color(msgs[0], f"{path} [{wanted[0][0]} message {pair.index}]", camera.size)
        depth = (rm.decode_depth(msgs[2], f"{path} [{wanted[2][0]} message {wanted[2][1]}]", camera.size)
                 if len(msgs) > 2 else None)
    except rm.WrongImageSize as exc:
        raise SkipFrame(exc.reason) from None
    scan = rm.decode_scan(msgs[1], f"{path} [{wanted[1][0]} message {wanted[1][1]}]")
    if depth is not None:
        lo, hi = opts.depth_range
        depth[(depth < lo) | (depth > hi)] = 0.0
    else:
        depth = np.zeros(camera.size, dtype=np.float32)
    return SourceFrame(rgb, depth, scan)
