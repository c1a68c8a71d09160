"""A sequence group's arrays checked against the schema before any of their data is read.

A store comes from anyone, and what a backend allocates to read an array is what the array
declares: a 42 KB file may declare 2**31 timestamps. So each array of
:data:`~msdpn_data.store.schema.ARRAYS` is checked from its metadata alone, before a byte of it
is read: it exists (unless optional), has the dtype and the shape the sequence's ``num_frames``
and camera say, a frame of it fits :data:`~msdpn_data.store.schema.MAX_FRAME_BYTES`, and the
store holds every chunk its shape declares (a missing chunk would read as zeros, so a store
stores them all): the frame count is bounded by what is on disk. The keys' bytes, the one size
the metadata sets, are checked by :func:`frame_keys` as they are decoded.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from msdpn_data.store import schema
from msdpn_data.store.errors import StoreError

if TYPE_CHECKING:
    from msdpn_data.store.backends import ReadHandle


def check_arrays(h: ReadHandle, group: str, where: str, n: int, height: int, width: int,
                 depth_dtype: str) -> None:
    """Raise StoreError, naming ``where`` and the array, if an array of the sequence ``group``
    (``n`` frames of ``height`` x ``width``) differs from the schema; reads no array data."""
    for name, spec in schema.ARRAYS.items():
        path = f"{group}/{name}"
        if not h.has(path):
            if spec.optional:
                continue
            raise StoreError(f"{where}: {name} is missing")
        dtype = np.dtype(depth_dtype if spec.dtype == schema.DEPTH_DTYPE else spec.dtype)
        got = h.dtype(path)
        if got != dtype:
            raise StoreError(f"{where}: {name} is {got}, expected {dtype}")
        shape, expected = h.shape(path), spec.expected(n, height, width)
        if len(shape) != len(expected) or any(e is not None and s != e for s, e in zip(shape, expected, strict=True)):
            raise StoreError(f"{where}: {name} is {shape_text(shape)}, expected {shape_text(expected)}")
        frame_bytes = math.prod(shape[1:]) * dtype.itemsize
        if spec.per_frame and frame_bytes > schema.MAX_FRAME_BYTES:
            raise StoreError(f"{where}: {name} is {shape_text(shape)}: {frame_bytes} bytes a frame, "
                             f"more than the {schema.MAX_FRAME_BYTES} a store may hold")
        declared, stored = h.chunk_counts(path)
        if stored < declared:
            raise StoreError(f"{where}: {name} is {shape_text(shape)} in {declared} chunks, of which "
                             f"the store holds {stored}")


def check_lidar_arrays(h: ReadHandle, group: str, where: str, lidar: dict | None) -> None:
    """Raise StoreError if a sequence with a LiDAR (its ``lidar`` attribute) lacks one of its
    arrays (its ring image only where ``rings`` is true); :func:`check_arrays` checked their
    layout where present."""
    if lidar is None:
        return
    needed = [schema.LIDAR_DEPTH, schema.LIDAR_CHECKSUM] + ([schema.LIDAR_RING] if lidar["rings"] else [])
    for name in needed:
        if not h.has(f"{group}/{name}"):
            raise StoreError(f"{where}: {name} is missing (the sequence has a LiDAR)")


def frame_keys(offsets: np.ndarray, raw: bytes, where: str) -> list[str]:
    """The ``n`` keys that ``key_utf8`` (``raw``) holds at ``offsets`` ``(n + 1,)``."""
    if offsets[0] != 0 or offsets[-1] != len(raw) or np.any(np.diff(offsets) < 0):
        raise StoreError(f"{where}: key_offsets do not cut the {len(raw)} bytes of key_utf8 "
                         f"(from 0, non-decreasing, to its end)")
    try:
        return [raw[offsets[i]:offsets[i + 1]].decode() for i in range(offsets.size - 1)]
    except UnicodeDecodeError as exc:
        raise StoreError(f"{where}: key_utf8 is not UTF-8 ({exc.reason} at byte {exc.start})") from None


def shape_text(shape: tuple[int | None, ...]) -> str:
    """``(6, 48, 64, 3)``, with ``*`` for a dimension of any size."""
    dims = ["*" if d is None else str(d) for d in shape]
    return f"({dims[0]},)" if len(dims) == 1 else f"({', '.join(dims)})"  # as a tuple prints
