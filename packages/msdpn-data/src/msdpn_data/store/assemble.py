"""Write a whole store in one go, from blocks of frames: the last step of a conversion, and the
body of ``copy_store``. The caller writes to a temporary path and renames it into place."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from msdpn_data.store import backends
from msdpn_data.store.errors import StoreError


@dataclass
class FrameBlock:
    """Consecutive frames of one sequence (``k`` frames).

    Attributes:
        rgb: ``(k, H, W, 3)`` uint8.
        depth: ``(k, H, W)`` uint16/uint32 millimetres, 0 = none.
        ranges: ``(k, B_block)`` float32 metres, NaN past each frame's beam count.
        beams: ``(k,)`` int32 beam count of each scan.
        params: ``(k, 4)`` float64 ``[angle_min, angle_increment, range_min, range_max]``.
        timestamp: ``(k,)`` float64 seconds.
        split: ``k`` split names.
        key: ``k`` frame keys.
        checksum: ``(k, 4)`` uint32 (see ``schema.frame_checksum``).
    """

    rgb: np.ndarray
    depth: np.ndarray
    ranges: np.ndarray
    beams: np.ndarray
    params: np.ndarray
    timestamp: np.ndarray
    split: list[str]
    key: list[str]
    checksum: np.ndarray

    def __len__(self) -> int:
        return len(self.key)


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


def write_store(path: Path, backend: str, root_attrs: dict[str, Any], plans: list[SequencePlan]) -> None:
    """Write a complete store at ``path`` (which must not exist). ``root_attrs`` holds every root
    attribute except ``complete``, which is set last."""
    depth_dtype = root_attrs["depth_encoding"]["dtype"]
    split_code = {s: i for i, s in enumerate(root_attrs["splits"])}
    out = backends.create_writer(path, backend)
    try:
        out.set_attrs("", {k: v for k, v in root_attrs.items() if k != "complete"} | {"complete": False})
        for plan in plans:
            _write_sequence(out, plan, depth_dtype, split_code)
        out.set_attrs("", {"complete": True})
    finally:
        out.close()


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
        pending.append(FrameBlock(block.rgb, block.depth, padded, block.beams, block.params,
                                  block.timestamp, block.split, block.key, block.checksum))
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
    arrays = {f: np.concatenate([getattr(b, f) for b in blocks])
              for f in ("rgb", "depth", "ranges", "beams", "params", "timestamp", "checksum")}
    return FrameBlock(**arrays, split=[x for b in blocks for x in b.split],
                      key=[x for b in blocks for x in b.key])


def _split(block: FrameBlock, k: int) -> tuple[FrameBlock, list[FrameBlock]]:
    def part(s: slice) -> FrameBlock:
        return FrameBlock(block.rgb[s], block.depth[s], block.ranges[s], block.beams[s],
                          block.params[s], block.timestamp[s], block.split[s], block.key[s],
                          block.checksum[s])

    rest = part(slice(k, None))
    return part(slice(0, k)), ([rest] if len(rest) else [])


def _write_sequence(out: backends.WriteHandle, plan: SequencePlan, depth_dtype: str,
                    split_code: dict[str, int]) -> None:
    g = f"sequences/{plan.name}"
    n, h, w, b = plan.num_frames, plan.height, plan.width, max(1, plan.beams_max)
    out.set_attrs(g, plan.attrs | {"num_frames": n})
    rgb = out.create_array(f"{g}/rgb", (n, h, w, 3), "uint8", per_frame=True)
    depth = out.create_array(f"{g}/depth", (n, h, w), depth_dtype, per_frame=True)
    ranges = out.create_array(f"{g}/scan_ranges", (n, b), "float32", per_frame=True)
    beams = np.zeros(n, np.int32)
    params = np.zeros((n, 4), np.float64)
    stamps = np.zeros(n, np.float64)
    codes = np.zeros(n, np.uint8)
    checksum = np.zeros((n, 4), np.uint32)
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
        beams[s], params[s], stamps[s], checksum[s] = block.beams, block.params, block.timestamp, block.checksum
        codes[s] = [split_code[x] for x in block.split]
        keys.extend(block.key)
        i += k
    if i != n:
        raise StoreError(f"sequence {plan.name}: {i} frames written, {n} planned")
    encoded = [k.encode() for k in keys]
    offsets = np.zeros(n + 1, np.int64)
    offsets[1:] = np.cumsum([len(e) for e in encoded])
    meta = {
        "scan_beams": beams, "scan_params": params, "timestamp": stamps, "split": codes,
        "key_offsets": offsets, "key_utf8": np.frombuffer(b"".join(encoded), np.uint8),
        "checksum": checksum,
    }
    for name, value in meta.items():
        arr = out.create_array(f"{g}/{name}", value.shape, value.dtype.name, per_frame=False)
        arr[...] = value
