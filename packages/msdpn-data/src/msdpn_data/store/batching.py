"""The frames of one sequence, checked, encoded and written as batch files: the share of writing
a store that any process can do.

A :class:`SequenceStager` (from :meth:`StoreWriter.stager`) checks each frame, encodes it as the
store does, and writes every full buffer as a batch file under a temporary ``*.tmp`` name in
the sidecar ``PATH.partial/`` (:mod:`~msdpn_data.store.sidecar`). The writer, in the process
holding the store's lock, then commits the returned :class:`StagedBatch` es, in order
(:meth:`StoreWriter.commit`): committing is a rename, so a kill before it leaves a stray ``.tmp``
that the next run deletes. Stagers are picklable, so conversion workers stage their sequences in
parallel while one writer commits.
"""

from __future__ import annotations

import itertools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.errors import writing
from msdpn_core.scan import LaserScan

from msdpn_data.store import schema, sidecar
from msdpn_data.store.assemble import LIDAR_FIELDS, FrameBlock
from msdpn_data.store.errors import StoreError

#: A batch is written once it holds this many bytes of images, whatever ``batch_frames`` says.
BUFFER_BYTES = 128 << 20
_names = itertools.count()  # temporary batch names: unique per process, with the pid


@dataclass(frozen=True)
class StagedBatch:
    """A batch file written under a temporary name, and what the writer records of it."""

    path: Path
    sequence: str
    key: list[str]
    split: list[str]
    beams_max: int


class SequenceStager:
    """Checks, encodes and buffers the frames of one sequence; :meth:`flush` writes the buffer.

    Args:
        store: the store's path (named in errors).
        sequence: the sequence's name.
        size: ``(H, W)`` of the sequence's camera: every frame's size.
        depth_encoding: the store's (:func:`msdpn_data.depth_encoding.depth_encoding`).
        batch_frames: frames per batch.
        known: keys of the frames the store already holds (adding one again is refused).
        complete: the store is complete: adding any frame is refused.
        lidar: the sequence's ``lidar`` attribute (``schema.LIDAR_KEYS``): every frame then has
            a LiDAR depth image, and its rings where ``lidar["rings"]``; ``None``: no frame has.
    """

    def __init__(self, store: Path, sequence: str, *, size: tuple[int, int],
                 depth_encoding: dict[str, Any], batch_frames: int, known: set[str],
                 complete: bool = False, lidar: dict[str, Any] | None = None) -> None:
        self.store = store
        self.sequence = sequence
        self.size = size
        self.depth_encoding = depth_encoding
        self.batch_frames = batch_frames
        self.known = set(known)
        self.complete = complete
        self.lidar = lidar
        self._buffer: list[dict[str, Any]] = []
        self._bytes = 0

    def has_frame(self, key: str) -> bool:
        """Whether frame ``key`` is in the store or in this stager."""
        return key in self.known

    def add_frame(self, *, key: str, rgb: np.ndarray, depth: np.ndarray, scan: LaserScan,
                  timestamp: float, split: str, lidar_depth: np.ndarray | None = None,
                  lidar_ring: np.ndarray | None = None) -> StagedBatch | None:
        """Check and buffer one frame (arguments as :meth:`StoreWriter.add_frame`); returns the
        staged batch when the buffer filled up, else ``None``."""
        where = f"{self.store}: frame {self.sequence}/{key}"
        if not isinstance(key, str) or not key:
            raise StoreError(f"{self.store}: frame of sequence {self.sequence}: key must be a "
                             f"non-empty string, got {key!r}")
        if key in self.known:
            raise StoreError(f"{where}: already in the store; check has_frame before add_frame")
        if self.complete:
            raise StoreError(f"{where}: {self.store} is already complete; delete it to convert again")
        h, w = self.size
        rgb = np.asarray(rgb)
        if rgb.dtype != np.uint8 or rgb.shape != (h, w, 3):
            raise StoreError(f"{where}: rgb is {rgb.dtype} {rgb.shape}, expected uint8 {(h, w, 3)} "
                             f"(the sequence camera's size)")
        depth = np.asarray(depth)
        if depth.shape != (h, w) or not (np.issubdtype(depth.dtype, np.floating) or np.issubdtype(depth.dtype, np.integer)):
            raise StoreError(f"{where}: depth is {depth.dtype} {depth.shape}, expected real {(h, w)} metres "
                             f"(the sequence camera's size)")
        if not isinstance(scan, LaserScan):
            raise StoreError(f"{where}: scan must be a LaserScan, got {type(scan).__name__}")
        if not schema.is_finite_number(timestamp):
            raise StoreError(f"{where}: timestamp must be a finite number of seconds, got {timestamp!r}")
        if not isinstance(split, str) or not split:
            raise StoreError(f"{where}: split must be a non-empty string, got {split!r}")
        depth_mm = schema.encode_depth(depth, self.depth_encoding, where)
        params = schema.scan_params(scan)
        rgb = np.array(rgb, order="C")  # a copy: the caller may reuse its buffer before we write
        frame = {
            "rgb": rgb, "depth": depth_mm, "ranges": scan.ranges,
            "params": params, "timestamp": float(timestamp), "split": split, "key": key,
            "checksum": schema.frame_checksum(rgb, depth_mm, scan.ranges, params, float(timestamp), split, key),
        }
        frame |= self._lidar(where, lidar_depth, lidar_ring)
        self._buffer.append(frame)
        self.known.add(key)
        self._bytes += rgb.nbytes + depth_mm.nbytes
        if len(self._buffer) >= self.batch_frames or self._bytes >= BUFFER_BYTES:
            return self.flush()
        return None

    def _lidar(self, where: str, depth: np.ndarray | None, ring: np.ndarray | None) -> dict[str, Any]:
        """A frame's LiDAR fields, checked against the sequence's ``lidar`` attribute."""
        if self.lidar is None:
            if depth is not None or ring is not None:
                raise StoreError(f"{where}: lidar_depth given, but the sequence was added without lidar")
            return {}
        rings = self.lidar["rings"]
        if depth is None or (ring is None) == rings:
            need = "lidar_depth and lidar_ring" if rings else "lidar_depth and no lidar_ring"
            raise StoreError(f"{where}: the sequence's lidar (rings: {str(rings).lower()}) needs {need}")
        depth = np.asarray(depth)
        if depth.shape != self.size or not np.issubdtype(depth.dtype, np.floating):
            raise StoreError(f"{where}: lidar_depth is {depth.dtype} {depth.shape}, expected float "
                             f"{self.size} metres")
        mm = schema.encode_depth(depth, self.depth_encoding, f"{where}: lidar_depth")
        if ring is not None:
            ring = np.array(ring, order="C")
            if ring.dtype != np.uint8 or ring.shape != self.size:
                raise StoreError(f"{where}: lidar_ring is {ring.dtype} {ring.shape}, expected uint8 {self.size}")
        self._bytes += mm.nbytes + (0 if ring is None else ring.nbytes)
        return {"lidar_depth": mm, "lidar_ring": ring, "lidar_checksum": schema.lidar_checksum(mm, ring)}

    def flush(self) -> StagedBatch | None:
        """Write the buffered frames as one batch file (fsynced); ``None`` if there are none.
        A full disk raises :class:`~msdpn_core.errors.DiskFullError` naming the batch file, which
        is removed, and keeps the frames buffered."""
        if not self._buffer:
            return None
        block = stack_block(self._buffer)
        path = sidecar.partial_dir(self.store) / f"staged-{os.getpid()}-{next(_names)}.h5.tmp"
        try:
            with writing(path):
                sidecar.write_batch_file(path, self.sequence, block)
        except BaseException:
            path.unlink(missing_ok=True)  # never committed: its room is the disk's again at once
            raise
        self._buffer, self._bytes = [], 0
        return StagedBatch(path, self.sequence, block.key, block.split, int(block.beams.max()))


def stack_block(frames: list[dict[str, Any]]) -> FrameBlock:
    """Stack buffered frames (dicts with the FrameBlock fields, one frame each) into a block."""
    beams = max(len(f["ranges"]) for f in frames)
    ranges = np.full((len(frames), beams), np.nan, np.float32)
    for i, f in enumerate(frames):
        ranges[i, : len(f["ranges"])] = f["ranges"]
    return FrameBlock(
        rgb=np.stack([f["rgb"] for f in frames]),
        depth=np.stack([f["depth"] for f in frames]),
        ranges=ranges,
        beams=np.array([len(f["ranges"]) for f in frames], np.int32),
        params=np.stack([f["params"] for f in frames]),
        timestamp=np.array([f["timestamp"] for f in frames], np.float64),
        split=[f["split"] for f in frames],
        key=[f["key"] for f in frames],
        checksum=np.stack([f["checksum"] for f in frames]),
        **{name: None if frames[0].get(name) is None else np.stack([f[name] for f in frames])
           for name in LIDAR_FIELDS},
    )
