"""Where ``msdpn-bench predict`` writes a stream of depth images, chosen by ``--out``'s suffix.

- ``X.mcap``: one MCAP file of ROS 2 messages (``rosbags``' writer), which Foxglove,
  ``ros2 bag play`` and ``rosbags`` open;
- ``X.bag``: a ROS 1 bag of the same messages;
- anything else: a folder of ``depth_mm/NNNNNN.png`` (uint16 millimetres, 0 = no value),
  ``preview/NNNNNN.png`` and, with ``--npy``, ``depth_m/NNNNNN.npy`` (float32 metres), numbered
  by the frame's number in its source.

The depth is at the input camera's size, aligned to its colour image, unless ``output_size`` is
``"model"`` (:meth:`~msdpn_bench.predict.frames.DepthFrame.at`); the previews are at the model's.

The bag and MCAP hold, per frame, ``/msdpn/depth`` (32FC1 metres, NaN = no value, REP 118),
``/msdpn/camera_info`` (the depth image's camera) and ``/msdpn/preview`` (JPEG), each with the
source image's stamp and ``frame_id``, and the input image and scan on their own topics with
their own headers (a bag's topics; ``/msdpn/input/image`` and ``/msdpn/input/scan`` for a
store). A file is written as ``X.partial`` beside ``X`` and renamed when it is finished, so an
``X`` that exists is complete: :meth:`finish` closes it (also after SIGINT or SIGTERM), and
:meth:`discard` (an error) leaves nothing behind.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from msdpn_data.ros import messages as rm

from msdpn_bench.predict import ros_messages as ro
from msdpn_bench.predict.frames import DepthFrame, PredictError
from msdpn_bench.predict.outputs import depth_to_png16, png_bytes, preview
from msdpn_bench.predict.sources import BagInput


class StreamWriter(Protocol):
    """What every output of a stream does."""

    path: Path
    summary_path: Path
    kind: str
    output_size: str

    def write(self, out: DepthFrame) -> None: ...

    def finish(self) -> None: ...

    def discard(self) -> None: ...


def summary_path(out: Path) -> Path:
    """``X.summary.json`` beside a file ``X.mcap`` / ``X.bag``; ``summary.json`` in a folder."""
    if out.suffix in (".mcap", ".bag"):
        return out.with_name(out.stem + ".summary.json")
    return out / "summary.json"


def open_writer(out: str | Path, *, npy: bool = False, scale: tuple[float, float] | None = None,
                output_size: str = "camera") -> StreamWriter:
    """The writer ``out``'s suffix chooses; ``scale``: the previews' colour range, metres
    (``None``: each frame's own); ``output_size``: the depth at the input camera's size
    (``"camera"``) or the model's. Refuses an ``out`` that exists (a folder: that holds files)."""
    out = Path(out)
    if out.suffix in (".mcap", ".bag"):
        if out.exists():
            raise PredictError(f"{out}: exists; remove it or choose another --out")
        return RosBagWriter(out, ros1=out.suffix == ".bag", scale=scale, output_size=output_size)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise PredictError(f"{out}: exists and is not an empty folder; remove it or choose another --out "
                           f"(.mcap and .bag write a file, any other name a folder)")
    return FolderWriter(out, npy=npy, scale=scale, output_size=output_size)


def _preview(out: DepthFrame, scale: tuple[float, float] | None) -> np.ndarray:
    return preview(out.rendered, out.depth, scale)  # type: ignore[arg-type]


class RosBagWriter:
    """An MCAP file of ROS 2 messages, or a ROS 1 bag (``ros1``)."""

    def __init__(self, out: Path, *, ros1: bool, scale: tuple[float, float] | None = None,
                 output_size: str = "camera") -> None:
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        self.path, self.summary_path, self.scale, self.output_size = out, summary_path(out), scale, output_size
        self.kind = "bag" if ros1 else "mcap"
        self.types = ro.RosTypes(ros1)
        self._partial = out.with_name(out.name + ".partial")  # a file (ROS 1), a folder (ROS 2)
        _remove(self._partial)  # what a killed run (SIGKILL) left
        out.parent.mkdir(parents=True, exist_ok=True)
        if ros1:
            self._writer: Any = Writer1(self._partial)
        else:
            self._writer = Writer2(self._partial, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._conns: dict[tuple[str, str], Any] = {}
        self.counts: dict[str, int] = {}

    def _put(self, topic: str, msgtype: str, stamp_ns: int, msg: Any) -> None:
        conn = self._conns.get((topic, msgtype))
        if conn is None:
            conn = self._conns[(topic, msgtype)] = self._writer.add_connection(topic, msgtype,
                                                                               typestore=self.types.store)
        self._writer.write(conn, stamp_ns, self.types.serialize(msg, msgtype))
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def write(self, out: DepthFrame) -> None:
        """The frame's inputs, depth, camera info and preview."""
        t = self.types
        frame, src = out.frame, out.frame.source
        stamp = frame.nanoseconds
        if isinstance(src, BagInput):
            for topic, msgtype, msg in ((src.scan_topic, rm.LASER_SCAN, src.scan),
                                        (src.image_topic, src.image_type, src.image)):
                copied = t.copy(msg, msgtype)
                self._put(topic, msgtype, rm.stamp_ns(copied) or stamp, copied)
        else:
            self._put(ro.INPUT_SCAN_TOPIC, rm.LASER_SCAN, stamp,
                      t.make(rm.LASER_SCAN, t.header(stamp, "laser"), ro.scan_fields(frame.scan)))
            self._put(ro.INPUT_IMAGE_TOPIC, rm.IMAGE, stamp,
                      t.make(rm.IMAGE, t.header(stamp, frame.frame_id), ro.rgb_image_fields(frame.rgb)))
        for m in ro.output_messages(out, self.scale, output_size=self.output_size):
            self._put(m.topic, m.msgtype, m.stamp_ns, t.make(m.msgtype, t.header(m.stamp_ns, m.frame_id), m.fields))

    def finish(self) -> None:
        """Close the file (its index and footer written) and give it its name."""
        self._writer.close()
        if self.kind == "bag":
            os.replace(self._partial, self.path)
        else:
            os.replace(self._partial / f"{self._partial.name}.mcap", self.path)
            shutil.rmtree(self._partial)

    def discard(self) -> None:
        """Remove what was written."""
        self._writer.abort()
        _remove(self._partial)


class FolderWriter:
    """A folder of 16-bit millimetre PNGs, previews and (``npy``) float32 metre arrays."""

    def __init__(self, out: Path, *, npy: bool = False, scale: tuple[float, float] | None = None,
                 output_size: str = "camera") -> None:
        self.path, self.summary_path, self.scale, self.kind = out, summary_path(out), scale, "folder"
        self.output_size = output_size
        self._created = not out.exists()
        self.dirs = {"depth_mm": out / "depth_mm", "preview": out / "preview"}
        if npy:
            self.dirs["depth_m"] = out / "depth_m"
        for d in self.dirs.values():
            d.mkdir(parents=True, exist_ok=True)
        self.counts: dict[str, int] = dict.fromkeys(self.dirs, 0)

    def write(self, out: DepthFrame) -> None:
        """``NNNNNN.png`` (and ``.npy``) of the frame, named by its number in the source."""
        name = f"{out.frame.index:06d}"
        depth, _ = out.at(self.output_size)
        _write_bytes(self.dirs["depth_mm"] / f"{name}.png", png_bytes(depth_to_png16(depth)))
        _write_bytes(self.dirs["preview"] / f"{name}.png", png_bytes(_preview(out, self.scale)[:, :, ::-1]))
        if "depth_m" in self.dirs:
            tmp = self.dirs["depth_m"] / f".{name}.npy.tmp"
            with open(tmp, "wb") as fh:
                np.save(fh, depth.astype(np.float32))
            os.replace(tmp, self.dirs["depth_m"] / f"{name}.npy")
        for key in self.dirs:
            self.counts[key] += 1

    def finish(self) -> None:
        """Nothing to close: every file is complete when written."""

    def discard(self) -> None:
        """Remove the folder if this run made it (else only what it wrote is left: whole files)."""
        if self._created:
            shutil.rmtree(self.path, ignore_errors=True)


def _write_bytes(path: Path, data: bytes) -> None:
    """Write ``path`` whole or not at all (a temporary file renamed)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
