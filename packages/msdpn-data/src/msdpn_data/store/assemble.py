"""Write a whole store from blocks of frames, sequence by sequence: the last step of a conversion
(which writes each sequence as soon as its frames are in, while others are still converted), and
the body of ``copy_store`` and ``merge_stores``. The caller writes to a temporary path and renames
it into place."""

from __future__ import annotations

import contextlib
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.errors import writing

from msdpn_data.store import backends, schema
from msdpn_data.store.codec import BLOSC, EncodedFrames
from msdpn_data.store.errors import StoreError


@dataclass
class FrameBlock:
    """Consecutive frames of one sequence (``k`` frames).

    Attributes:
        rgb: ``(k, H, W, 3)`` uint8, or its encoded chunks.
        depth: ``(k, H, W)`` uint16/uint32 millimetres, 0 = none, or its encoded chunks.
        ranges: ``(k, B_block)`` float32 metres, NaN past each frame's beam count.
        beams: ``(k,)`` int32 beam count of each scan.
        params: ``(k, 4)`` float64 ``[angle_min, angle_increment, range_min, range_max]``.
        timestamp: ``(k,)`` float64 seconds.
        split: ``k`` split names.
        key: ``k`` frame keys.
        checksum: ``(k, 4)`` uint32 (see ``schema.frame_checksum``).
        lidar_depth: ``(k, H, W)`` millimetres (or chunks) of a sequence with a LiDAR, else ``None``.
        lidar_ring: ``(k, H, W)`` uint8 (or chunks) where its rings are known, else ``None``.
        lidar_checksum: ``(k,)`` uint32 (see ``schema.lidar_checksum``) with ``lidar_depth``.
    """

    rgb: np.ndarray | EncodedFrames
    depth: np.ndarray | EncodedFrames
    ranges: np.ndarray
    beams: np.ndarray
    params: np.ndarray
    timestamp: np.ndarray
    split: list[str]
    key: list[str]
    checksum: np.ndarray
    lidar_depth: np.ndarray | EncodedFrames | None = None
    lidar_ring: np.ndarray | EncodedFrames | None = None
    lidar_checksum: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.key)

    def part(self, s: slice) -> FrameBlock:
        """Frames ``s`` of the block."""
        return FrameBlock(**{f.name: None if getattr(self, f.name) is None else getattr(self, f.name)[s]
                             for f in fields(self)})


#: The FrameBlock fields a sequence without a LiDAR leaves ``None``.
LIDAR_FIELDS = ("lidar_depth", "lidar_ring", "lidar_checksum")


@dataclass
class SequencePlan:
    """One sequence to write: its attributes, sizes, and a function yielding its blocks in order."""

    name: str
    attrs: dict[str, Any]
    num_frames: int
    height: int
    width: int
    beams_max: int
    blocks: Callable[[], Iterator[FrameBlock]]


def write_store(path: Path, backend: str, root_attrs: dict[str, Any], plans: list[SequencePlan],
                codec: str = BLOSC) -> None:
    """Write a complete store at ``path`` (which must not exist) in one go (:class:`StoreAssembler`),
    its frames in ``codec``."""
    out = StoreAssembler(path, backend, depth_dtype=root_attrs["depth_encoding"]["dtype"],
                         min_valid_beams=root_attrs[schema.MIN_VALID_BEAMS], codec=codec)
    try:
        for plan in plans:
            out.add(plan)
        out.finish(root_attrs)
    except BaseException:
        out.abandon()
        raise


class StoreAssembler:
    """Writes a store at ``path`` (which must not exist): the sequences one by one, in order
    (:meth:`add`), then what needs them all (:meth:`finish`): each sequence's ``split`` codes,
    which index the sorted names of every split, and the root attributes, ``complete`` last.
    The file's layout depends only on what it holds, not on when each sequence came. A full
    disk raises :class:`~msdpn_core.errors.DiskFullError` naming ``path``.

    Args:
        depth_dtype: the store's depth encoding dtype.
        min_valid_beams: each sequence gets its ``flags``, computed here from the scans (so a
            copy or a merge computes the same flags).
        codec: the frames' codec (:data:`~msdpn_data.store.codec.CODECS`).
    """

    def __init__(self, path: Path, backend: str, *, depth_dtype: str, min_valid_beams: int,
                 codec: str = BLOSC) -> None:
        self.path = path
        with writing(path):
            self._out = backends.create_writer(path, backend, codec)
        self._depth_dtype = depth_dtype
        self._min_valid_beams = min_valid_beams
        self._splits: list[tuple[str, list[str]]] = []  # each sequence written: its frames' splits
        self._closed = False

    def add(self, plan: SequencePlan, *, durable: bool = True) -> None:
        """Write the sequence ``plan`` describes, all but its ``split`` codes, and flush it; with
        ``durable``, to the disk at once (else the end's fsync makes it so)."""
        splits: list[str] = []

        def blocks() -> Iterator[FrameBlock]:
            for block in plan.blocks():
                splits.extend(block.split)
                yield block

        with writing(self.path):
            _write_sequence(self._out, replace(plan, blocks=blocks), self._depth_dtype, self._min_valid_beams)
            # flushed always, so that the file's layout does not depend on what is durable when; to
            # disk now while a conversion's workers still run: the fsync at the end (HDF5) or
            # os.sync (zarr) then waits for the last sequences only
            self._out.sync(durable)
        self._splits.append((plan.name, splits))

    def finish(self, root_attrs: dict[str, Any]) -> None:
        """Write the split codes and ``root_attrs`` (all but ``complete``, set last), and close."""
        code = {s: i for i, s in enumerate(root_attrs["splits"])}
        with writing(self.path):
            for name, splits in self._splits:
                codes = np.array([code[x] for x in splits], np.uint8)
                self._out.create_array(f"sequences/{name}/split", codes.shape, "uint8", per_frame=False)[...] = codes
            self._out.set_attrs("", {k: v for k, v in root_attrs.items() if k != "complete"} | {"complete": False})
            self._out.set_attrs("", {"complete": True})
            self.close()

    def close(self) -> None:
        """Close the file, finished or not (an unfinished one is left for the caller to delete)."""
        if not self._closed:
            self._closed = True
            self._out.close()

    def abandon(self) -> None:
        """Close and delete the unfinished store after a failure (a full disk, an interrupt):
        whatever closing it raises, the failure's own error is the one to report."""
        with contextlib.suppress(Exception):
            self.close()
        remove(self.path)


def remove(path: Path) -> None:
    """Delete a store, a file or a directory, if it is there."""
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()


#: Frames per write. Fixed, so that the HDF5 file's layout (the order chunks are allocated in)
#: depends only on the frames, not on how the caller's blocks happened to be cut.
WRITE_FRAMES = 16


def _reblock(blocks: Iterator[FrameBlock], beams: int) -> Iterator[FrameBlock]:
    """Re-cut ``blocks`` into blocks of ``WRITE_FRAMES`` frames (the last may be shorter), with
    ``ranges`` padded with NaN to ``beams`` columns."""
    pending: list[FrameBlock] = []
    count = 0
    for block in blocks:
        padded = np.full((len(block), beams), np.nan, np.float32)
        padded[:, : block.ranges.shape[1]] = block.ranges
        pending.append(replace(block, ranges=padded))
        count += len(block)
        while count >= WRITE_FRAMES:
            head, pending = _split(_concat(pending), WRITE_FRAMES)
            count -= WRITE_FRAMES
            yield head
    if count:
        yield _concat(pending)


def _concat(blocks: list[FrameBlock]) -> FrameBlock:
    if len(blocks) == 1:
        return blocks[0]
    arrays = {f.name: _join([getattr(b, f.name) for b in blocks])
              for f in fields(FrameBlock) if f.name not in ("split", "key")}
    return FrameBlock(**arrays, split=[x for b in blocks for x in b.split],
                      key=[x for b in blocks for x in b.key])


def _join(parts: list[Any]) -> Any:
    if parts[0] is None:  # a sequence without a LiDAR
        return None
    if isinstance(parts[0], EncodedFrames):  # a plan gives one kind or the other
        return EncodedFrames([c for p in parts for c in p.chunks])
    return np.concatenate(parts)


def _split(block: FrameBlock, k: int) -> tuple[FrameBlock, list[FrameBlock]]:
    rest = block.part(slice(k, None))
    return block.part(slice(0, k)), ([rest] if len(rest) else [])


def _write_sequence(out: backends.WriteHandle, plan: SequencePlan, depth_dtype: str,
                    min_valid_beams: int) -> None:
    """Write one sequence but its split codes."""
    g = f"sequences/{plan.name}"
    n, h, w, b = plan.num_frames, plan.height, plan.width, max(1, plan.beams_max)
    out.set_attrs(g, plan.attrs | {"num_frames": n})
    rgb = out.create_array(f"{g}/rgb", (n, h, w, 3), "uint8", per_frame=True)
    depth = out.create_array(f"{g}/depth", (n, h, w), depth_dtype, per_frame=True)
    ranges = out.create_array(f"{g}/scan_ranges", (n, b), "float32", per_frame=True)
    lidar = plan.attrs.get(schema.LIDAR)
    lidar_arrays = {}
    if lidar is not None:
        lidar_arrays["lidar_depth"] = out.create_array(f"{g}/{schema.LIDAR_DEPTH}", (n, h, w), depth_dtype,
                                                       per_frame=True)
        if lidar["rings"]:
            lidar_arrays["lidar_ring"] = out.create_array(f"{g}/{schema.LIDAR_RING}", (n, h, w), "uint8",
                                                          per_frame=True)
    lidar_checksum = np.zeros(n, np.uint32)
    beams = np.zeros(n, np.int32)
    params = np.zeros((n, 4), np.float64)
    stamps = np.zeros(n, np.float64)
    checksum = np.zeros((n, 4), np.uint32)
    valid = np.zeros(n, np.int64)
    keys: list[str] = []
    i = 0
    for block in _reblock(plan.blocks(), b):
        k = len(block)
        if i + k > n:
            raise StoreError(f"sequence {plan.name}: more frames than the {n} planned")
        s = slice(i, i + k)
        rgb[s] = block.rgb
        depth[s] = block.depth
        ranges[s] = block.ranges
        for name, array in lidar_arrays.items():
            array[s] = getattr(block, name)
        if lidar is not None:
            lidar_checksum[s] = block.lidar_checksum
        beams[s], params[s], stamps[s], checksum[s] = block.beams, block.params, block.timestamp, block.checksum
        valid[s] = schema.valid_beams(block.ranges, block.beams, block.params)
        keys.extend(block.key)
        i += k
    if i != n:
        raise StoreError(f"sequence {plan.name}: {i} frames written, {n} planned")
    encoded = [k.encode() for k in keys]
    offsets = np.zeros(n + 1, np.int64)
    offsets[1:] = np.cumsum([len(e) for e in encoded])
    meta = {
        "scan_beams": beams, "scan_params": params, "timestamp": stamps,
        "key_offsets": offsets, "key_utf8": np.frombuffer(b"".join(encoded), np.uint8),
        "checksum": checksum, schema.FLAGS: schema.frame_flags(valid, min_valid_beams),
    }
    if lidar is not None:
        meta[schema.LIDAR_CHECKSUM] = lidar_checksum
    for name, value in meta.items():
        arr = out.create_array(f"{g}/{name}", value.shape, value.dtype.name, per_frame=False)
        arr[...] = value
