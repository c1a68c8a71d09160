"""Where ``msdpn-bench predict`` takes frames from: files, a store, or a recording (ROS bags).

One frame is a :class:`~msdpn_bench.predict.frames.RigFrame`, like every frame of a stream:
:func:`frame_from_files` (an image, a scan and a rig file) and :func:`frame_from_store` (a store
frame with its sequence's rig and ground truth). Many frames are an iterable of them, read
lazily (one frame in memory at a time), with what it knows about itself for the summary:
``total`` images, ``skipped`` frames (each with its reason) and ``describe()``.

A recording is read as ``msdpn-data convert rosbag`` reads it (:mod:`msdpn_data.ros.bag`): the
same topic auto-detection and flags, the same pairing of each image with the scan nearest in
time, the rig from a rig file or from the bag's ``/tf_static`` and CameraInfo, checked by the
same rules (:mod:`msdpn_data.ros.rig`), and the same reasons for leaving an image out.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.calibration import Rig, read_rig
from msdpn_data.converters.jobs import SkipFrame
from msdpn_data.files import read_color_image, read_depth_png, read_scan_file
from msdpn_data.handle import DatasetHandle
from msdpn_data.ros import bag as rb
from msdpn_data.ros import messages as rm
from msdpn_data.ros.rig import rig_from_tf

from msdpn_bench.predict.frames import PredictError, RigFrame


def frame_from_files(image: str | Path, scan: str | Path, rig: str | Path, gt: str | Path | None = None) -> RigFrame:
    """An image, its scan and the rig file (docs/rig-file.md), and optionally a 16-bit
    millimetre ground-truth PNG: one frame (the formats: :mod:`msdpn_data.files`)."""
    calibration: Rig = read_rig(rig)
    size = calibration.camera.size
    return RigFrame(rgb=read_color_image(Path(image), size), scan=read_scan_file(Path(scan), calibration.laser),
                    rig=calibration, name=f"{image} + {scan}",
                    gt=read_depth_png(Path(gt), size) if gt is not None else None)


def frame_from_store(dataset: DatasetHandle, index: int) -> RigFrame:
    """Frame ``index`` of a store (as ``msdpn-data info`` counts them), with its sequence's rig
    and its ground truth."""
    store, path = dataset.store, dataset.path
    if not 0 <= index < len(store):
        raise PredictError(f"{path}: frame {index} out of range; the store has {len(store)} "
                           f"frames (0..{len(store) - 1})")
    item = store[index]
    return RigFrame(rgb=item.rgb, scan=item.scan, rig=store.sequences[item.sequence],
                    stamp=float(item.timestamp), frame_id="camera", index=int(item.index),
                    name=f"{path} frame {int(item.index)} ({item.sequence}/{item.key})", gt=item.depth)


@dataclass(frozen=True)
class Skipped:
    """A frame of the source that makes no prediction.

    Attributes:
        index: its number in the source (an image of the recording, a frame of the store).
        stamp: seconds.
        reason: why it is left out.
    """

    index: int
    stamp: float
    reason: str


@dataclass(frozen=True)
class BagInput:
    """What a recording read for one frame, passed to the writers through ``RigFrame.source``.

    Attributes:
        image: the deserialised image message (Image or CompressedImage).
        scan: the deserialised LaserScan message.
        image_topic: the image's topic.
        scan_topic: the scan's topic.
        image_type: the image's message type.
    """

    image: Any
    scan: Any
    image_topic: str
    scan_topic: str
    image_type: str


class BagFrames:
    """The paired frames of one recording: a ROS 1 ``.bag``, a ROS 2 bag folder, a bare
    ``.mcap``, or the ``.bag`` files of one recording split over several.

    Args:
        bags: the recording's paths.
        options: topics, rig file and pairing tolerance, as ``msdpn-data convert rosbag`` takes
            them (:class:`~msdpn_data.ros.bag.RosbagOptions`).
        frames: ``(A, B)``: only images A to B-1 (``None``: from the first, to the last).
        strict: refuse an MCAP cut off mid-write (else its complete messages are read, and
            ``plan.cut`` says so in one line).

    Raises:
        PredictError: no image of the recording pairs with a scan.
    """

    def __init__(self, bags: Sequence[Path], options: rb.RosbagOptions,
                 frames: tuple[int | None, int | None] = (None, None), strict: bool = False) -> None:
        files = rb.bag_files(tuple(bags))
        self.files = files
        where = files[0]
        self.plan, self.notes = rb.plan_bag(files[0] if len(files) == 1 else files, options,
                                            rb.bag_name(where), strict=strict)
        opts = self.plan.opts
        pairing = rb.pair_frames(self.plan)
        lo, hi = frames
        pairs = pairing.pairs[lo:hi]
        self.pairing = rb.BagPairing(pairs, pairing.topics, pairing.last_use)
        self.total = len(pairs)
        self.skipped = [Skipped(p.index, p.time_ns * 1e-9, p.skip_reason) for p in pairs if p.skip_reason]
        if pairs and len(self.skipped) == len(pairs):
            reasons = sorted({s.reason for s in self.skipped})
            raise PredictError(f"{where}: no image of {opts.image_topic} pairs with a scan of {opts.scan_topic} "
                               f"({len(pairs)} images: {'; '.join(reasons)}); check --scan-topic, or widen "
                               f"--tolerance-ms")
        if not pairs:
            raise PredictError(f"{where}: --frames leaves no image ({len(pairing.pairs)} images of "
                               f"{opts.image_topic} in the recording)")
        self._rig: Rig | None = read_rig(opts.rig) if opts.rig is not None else None

    def _rig_for(self, scan: Any) -> Rig:
        """The rig file's, or one made of the bag's geometry and the first scan's layout."""
        if self._rig is None:
            geo = self.plan.geometry
            self._rig = rig_from_tf(geo.camera, geo.laser_to_camera, geo.gravity, scan)
        return self._rig

    def __iter__(self) -> Iterator[RigFrame]:
        opts, where = self.plan.opts, self.plan.where
        for pair, msgs in rb.read_pairs(self.plan, self.pairing):
            try:
                frame = rb.decode_pair(self.plan, pair, msgs)
            except SkipFrame as skip:  # an image of another size than the camera's, not decoded
                bisect.insort(self.skipped, Skipped(pair.index, pair.time_ns * 1e-9, skip.reason), key=lambda s: s.index)
                continue
            image, scan = msgs[0], msgs[1]
            kind = rm.IMAGE if hasattr(image, "encoding") else rm.COMPRESSED_IMAGE
            yield RigFrame(rgb=frame.rgb, scan=frame.scan, rig=self._rig_for(frame.scan),
                           stamp=pair.time_ns * 1e-9, stamp_ns=pair.time_ns, frame_id=str(image.header.frame_id),
                           index=pair.index,
                           name=f"{where} [{opts.image_topic} message {pair.index}]",
                           source=BagInput(image, scan, str(opts.image_topic), str(opts.scan_topic), kind))

    @property
    def camera_size(self) -> tuple[int, int]:
        """``(H, W)`` of the recording's images."""
        return self.plan.geometry.camera.size

    def describe(self) -> dict[str, Any]:
        """The source as the summary records it."""
        opts = self.plan.opts
        return {"kind": "bag", "paths": [str(p) for p in self.files], "image_topic": opts.image_topic,
                "scan_topic": opts.scan_topic, "camera_info_topic": opts.camera_info_topic,
                "rig": str(opts.rig) if opts.rig else None, "tolerance_ms": opts.tolerance * 1e3,
                "intrinsics": self.plan.provenance.get("intrinsics"),
                "extrinsics": self.plan.provenance.get("extrinsics"), "notes": list(self.notes)}


@dataclass
class StoreFrames:
    """Frames of a store: a range of indices, or a split.

    Args:
        dataset: the store's handle.
        frames: ``(A, B)``: store frames A to B-1 (``None``: from the first, to the last).
        split: instead, every frame of this split.
    """

    dataset: DatasetHandle
    frames: tuple[int | None, int | None] | None = None
    split: str | None = None
    indices: np.ndarray = field(init=False)
    skipped: list[Skipped] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        store, path = self.dataset.store, self.dataset.path
        if self.split is not None:
            self.indices = store.indices(split=self.split)
            if not self.indices.size:
                sizes = ", ".join(f"{k} ({v})" for k, v in self.dataset.split_sizes.items()) or "none"
                raise PredictError(f"{path}: no frame of split {self.split!r}; its splits: {sizes}")
        else:
            lo, hi = self.frames or (None, None)
            n = len(store)
            if (lo or 0) >= n:
                raise PredictError(f"{path}: --frames starts at {lo}, but the store has {n} frames (0..{n - 1})")
            self.indices = np.arange(n)[lo:hi]
            if not self.indices.size:
                raise PredictError(f"{path}: --frames {lo}:{hi} holds no frame")
        self.total = int(self.indices.size)

    def __iter__(self) -> Iterator[RigFrame]:
        for i in self.indices:
            yield frame_from_store(self.dataset, int(i))

    @property
    def camera_size(self) -> tuple[int, int]:
        """``(H, W)`` of the first frame's camera."""
        return self.dataset.store.read(int(self.indices[0]), ("camera",))["camera"].size

    def describe(self) -> dict[str, Any]:
        """The source as the summary records it."""
        lo, hi = self.frames or (None, None)
        return {"kind": "store", "path": str(self.dataset.path), "dataset": self.dataset.name,
                "split": self.split, "frames": None if self.split else f"{'' if lo is None else lo}:{'' if hi is None else hi}"}
