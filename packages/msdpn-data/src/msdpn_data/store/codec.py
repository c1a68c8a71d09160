"""The frame codec both backends share: one Blosc/LZ4 chunk per frame (numcodecs, which zarr
depends on), with or without byte shuffle, whichever is smaller (:func:`compress_frame`).

That is the ``blosc`` codec, every store's unless copied with another (:data:`CODECS`): ``gzip``
writes the frames through the backend's own deflate filter instead, for readers that have
nothing else (HDFView, MATLAB, plain h5py); it is smaller to ship and slower to read.

Both backends write and read these chunks themselves (:mod:`~msdpn_data.store.hdf5`,
:mod:`~msdpn_data.store.zarr`), and a store's chunks are those bytes whatever the backend, so
assembling or copying a store moves chunks (:class:`EncodedFrames`) without decoding them.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numcodecs import blosc

#: Blosc's settings: LZ4 at level 5, byte shuffle (1) where it makes the chunk smaller. HDF5's
#: Blosc filter names LZ4 by its compressor code (1), zarr's codec by its name.
CNAME, CLEVEL, SHUFFLE, LZ4_CODE = b"lz4", 5, 1, 1
#: The frame codecs a store can be written with; the first is the default.
BLOSC, GZIP = "blosc", "gzip"
CODECS = (BLOSC, GZIP)
#: Deflate's level for ``gzip`` (HDF5's and zarr's filter alike): h5py's default, near the
#: smallest files at a fraction of level 9's time.
GZIP_LEVEL = 4


def compress_frame(frame: np.ndarray) -> bytes:
    """One frame's chunk: Blosc/LZ4 over the C-order bytes, byte-shuffled or not, whichever is
    smaller. Dense depth shrinks more shuffled, sparse depth (a projected LiDAR) unshuffled, and
    the smaller chunk also decodes faster; Blosc's header records the choice for any reader."""
    data = np.ascontiguousarray(frame)
    shuffled = _compress(data, SHUFFLE)
    if data.dtype.itemsize == 1:  # bytes have nothing to shuffle
        return shuffled
    plain = _compress(data, blosc.NOSHUFFLE)
    return plain if len(plain) < len(shuffled) else shuffled


def _compress(data: np.ndarray, shuffle: int) -> bytes:
    """Blosc/LZ4 in one thread: Blosc's threads lay a chunk's blocks out in the order they finish,
    so the same frame could give other bytes (a KITTI depth frame did), and stores made by
    different runs would differ."""
    threads, blosc.use_threads = blosc.use_threads, False
    try:
        return blosc.compress(data, CNAME, CLEVEL, shuffle)
    finally:
        blosc.use_threads = threads


@dataclass(frozen=True)
class EncodedFrames:
    """Frames already encoded as the store's chunks (:func:`compress_frame`), one ``bytes`` each:
    written as they are. Assembling a store from its staged batches copies their chunks so,
    instead of decoding and encoding every image again (most of the assembly's time)."""

    chunks: list[bytes]

    def __len__(self) -> int:
        return len(self.chunks)

    def __getitem__(self, part: slice) -> EncodedFrames:
        return EncodedFrames(self.chunks[part])


def frame_chunks(frames: np.ndarray | EncodedFrames) -> Iterator[bytes]:
    """Each frame's chunk: as it is, or encoded (``frames`` ``(k, ...)``)."""
    if isinstance(frames, EncodedFrames):
        yield from frames.chunks
    else:
        for frame in frames:
            yield compress_frame(frame)


def decoded(frames: np.ndarray | EncodedFrames, dtype: np.dtype, shape: tuple[int, ...]) -> np.ndarray:
    """``frames`` as a ``(k, *shape)`` array: as it is, or each chunk decoded."""
    if not isinstance(frames, EncodedFrames):
        return frames
    out = np.empty((len(frames), *shape), dtype)
    for i, chunk in enumerate(frames.chunks):
        out[i] = decompress_frame(chunk, dtype, shape)
    return out


#: Blosc's header is 16 bytes and a chunk never exceeds its data by more; bit 0x02 of the flags
#: (byte 2) says the data follow the header as they are, because Blosc could not shrink them
#: (noisy colour images, for one).
_HEADER, _MEMCPYED = 16, 0x02


def chunk_buffer(dtype: np.dtype, shape: tuple[int, ...]) -> np.ndarray:
    """A new ``uint8`` buffer that holds any Blosc chunk of one ``shape`` frame."""
    return np.empty(math.prod(shape) * np.dtype(dtype).itemsize + _HEADER, np.uint8)


def decompress_frame(raw: bytes | np.ndarray, dtype: np.dtype, shape: tuple[int, ...]) -> np.ndarray:
    """Decode a chunk into a writable ``shape`` array.

    The Blosc header's sizes (bytes 4-8 uncompressed, 12-16 compressed, little-endian) are
    checked first, so a damaged chunk raises instead of leaving part of the array undefined.
    A chunk given as a ``uint8`` array of its own (:func:`chunk_buffer`) that Blosc stored as is
    comes back as a view of that array: the frame is not copied again.
    """
    expected = math.prod(shape) * np.dtype(dtype).itemsize
    header = bytes(raw[:_HEADER])
    nbytes = int.from_bytes(header[4:8], "little") if len(header) == _HEADER else -1
    cbytes = int.from_bytes(header[12:16], "little") if len(header) == _HEADER else -1
    if nbytes != expected or cbytes != len(raw):
        raise ValueError(f"damaged chunk: its header says {nbytes} bytes in {cbytes}, "
                         f"expected {expected} bytes in {len(raw)}")
    if isinstance(raw, np.ndarray) and header[2] & _MEMCPYED and cbytes == _HEADER + nbytes:
        return raw[_HEADER:].view(dtype).reshape(shape)
    out = np.empty(shape, dtype)
    blosc.decompress(raw, out)
    return out
