"""The two backends: HDF5 (one file, h5py) and zarr v3 (a directory), behind one small interface.

Both hold the same tree: root attributes, and one group per sequence under ``sequences/`` with
the arrays of :mod:`msdpn_data.store.schema`. Attributes are JSON values: zarr keeps them
natively, HDF5 keeps each as a JSON text attribute. Frame arrays are chunked one frame per chunk
and compressed with Blosc/LZ4 in both backends (numcodecs, which zarr depends on), each chunk
with or without byte shuffle, whichever is smaller (:func:`compress_frame`). In HDF5 that is the
registered Blosc filter (id 32001, readable elsewhere with hdf5plugin), written and read as raw
chunks (``write_direct_chunk``/``read_direct_chunk``) because h5py's own LZF decodes at about
150 MB/s here, too slow for the loader. In zarr the frame chunks are written and read as chunk
files directly, which also bypasses zarr's per-call overhead (about 1 ms). Metadata arrays are
one chunk each.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import h5py
import numpy as np
from msdpn_core.errors import one_line
from numcodecs import blosc

from msdpn_data.store.errors import StoreError

HDF5_SUFFIXES = (".h5", ".hdf5")
ZARR_SUFFIXES = (".zarr",)
BACKENDS = ("hdf5", "zarr")


def backend_for(path: Path, backend: str | None = None) -> str:
    """``"hdf5"`` or ``"zarr"``: the explicit ``backend``, else from the suffix, else from what is
    on disk (a directory is zarr), else HDF5, the default."""
    if backend is not None:
        if backend not in BACKENDS:
            raise StoreError(f"{path}: unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
        return backend
    suffix = path.suffix.lower()
    if suffix in ZARR_SUFFIXES:
        return "zarr"
    if suffix in HDF5_SUFFIXES:
        return "hdf5"
    return "zarr" if path.is_dir() else "hdf5"


class ArrayWriter(Protocol):
    def __setitem__(self, key: slice, value: np.ndarray | EncodedFrames) -> None: ...


class WriteHandle(Protocol):
    def set_attrs(self, group: str, attrs: dict[str, Any]) -> None: ...
    def create_array(self, name: str, shape: tuple[int, ...], dtype: str, *, per_frame: bool) -> ArrayWriter: ...
    def sync(self) -> None: ...
    def close(self) -> None: ...


class ReadHandle(Protocol):
    def attrs(self, group: str) -> dict[str, Any]: ...
    def groups(self, group: str) -> list[str]: ...
    def has(self, name: str) -> bool: ...
    def shape(self, name: str) -> tuple[int, ...]: ...
    def dtype(self, name: str) -> np.dtype: ...
    def read(self, name: str) -> np.ndarray: ...
    def frame(self, name: str, i: int) -> np.ndarray: ...
    def close(self) -> None: ...


# ---------------------------------------------------------------- the frame codec

#: HDF5's registered filter id of Blosc, and its parameters: filter revision 2, Blosc format 2,
#: then typesize, chunk bytes, level 5, byte shuffle (1), LZ4 (compressor code 1).
BLOSC_FILTER = 32001
_CNAME, _CLEVEL, _SHUFFLE, _LZ4_CODE = b"lz4", 5, 1, 1


def compress_frame(frame: np.ndarray) -> bytes:
    """One frame's chunk: Blosc/LZ4 over the C-order bytes, byte-shuffled or not, whichever is
    smaller. Dense depth shrinks more shuffled, sparse depth (a projected LiDAR) unshuffled, and
    the smaller chunk also decodes faster; Blosc's header records the choice for any reader."""
    data = np.ascontiguousarray(frame)
    shuffled = _compress(data, _SHUFFLE)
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
        return blosc.compress(data, _CNAME, _CLEVEL, shuffle)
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


# ---------------------------------------------------------------- HDF5

class Hdf5Writer:
    """Writes a new HDF5 store file; ``close`` flushes and fsyncs it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.f = h5py.File(path, "w", track_order=False)

    def set_attrs(self, group: str, attrs: dict[str, Any]) -> None:
        node = self.f.require_group(group) if group else self.f
        for k, v in sorted(attrs.items()):  # sorted: the file's bytes must not depend on dict order
            node.attrs[k] = json.dumps(v, sort_keys=True, separators=(",", ":"))

    def create_array(self, name: str, shape: tuple[int, ...], dtype: str, *, per_frame: bool) -> ArrayWriter:
        if not per_frame:
            return self.f.create_dataset(name, shape=shape, dtype=dtype, track_times=False)
        return create_frame_dataset(self.f, name, shape, dtype)

    def sync(self) -> None:
        """Make what is written so far durable (the writes' own cost is then spread out)."""
        self.f.flush()
        with open(self.path, "rb") as fh:
            os.fsync(fh.fileno())

    def close(self) -> None:
        self.f.close()
        with open(self.path, "rb+") as fh:
            os.fsync(fh.fileno())


def create_frame_dataset(group: h5py.Group, name: str, shape: tuple[int, ...], dtype: Any) -> _DirectChunks:
    """An HDF5 dataset of frames, one Blosc-filtered chunk per frame, written as raw chunks."""
    dt = np.dtype(dtype)
    opts = (2, 2, dt.itemsize, int(np.prod(shape[1:])) * dt.itemsize, _CLEVEL, _SHUFFLE, _LZ4_CODE)
    ds = group.create_dataset(
        name, shape=shape, dtype=dt, chunks=(1, *shape[1:]), compression=BLOSC_FILTER,
        compression_opts=opts, allow_unknown_filter=True, track_times=False,
        maxshape=(None, *shape[1:]) if shape[0] == 0 else None,
    )
    return _DirectChunks(ds)


def _is_blosc(ds: h5py.Dataset) -> bool:
    plist = ds.id.get_create_plist()
    return plist.get_nfilters() == 1 and plist.get_filter(0)[0] == BLOSC_FILTER


def read_frame(ds: h5py.Dataset, i: int, blosc: bool | None = None) -> np.ndarray:
    """Frame ``i`` of an HDF5 frame dataset; Blosc chunks are decoded here, others by HDF5."""
    return _Hdf5Frames(ds, blosc).read(i)


class _Hdf5Frames:
    """One frame dataset with its layout looked up once: h5py's ``ndim`` and ``dtype`` cost
    microseconds per access, several times per frame.

    Given the file's descriptor ``fd``, chunks are read with ``os.preadv`` at addresses taken
    from one pass over HDF5's chunk index (at the first read): HDF5's per-chunk lookup costs
    more than reading a small chunk. Without it, ``read_direct_chunk`` does both.
    """

    def __init__(self, ds: h5py.Dataset, blosc: bool | None = None, fd: int | None = None) -> None:
        self.ds = ds
        self.blosc = _is_blosc(ds) if blosc is None else blosc
        self.count, *frame_shape = ds.shape
        self.shape = tuple(frame_shape)
        self.dtype = ds.dtype
        self.zeros = (0,) * len(self.shape)
        self.fd = fd
        self._chunks: np.ndarray | None = None  # (count, 3): address, size, filter mask

    def _chunk_table(self) -> np.ndarray:
        table = np.full((self.count, 3), -1, np.int64)  # -1: the frame has no chunk

        def visit(info: Any) -> None:
            table[info.chunk_offset[0]] = (info.byte_offset, info.size, info.filter_mask)

        self.ds.id.chunk_iter(visit)
        return table

    def read(self, i: int) -> np.ndarray:
        if not self.blosc:
            return self.ds[i]
        if not 0 <= i < self.count:
            raise IndexError(f"frame {i} out of range for {self.ds.name}")
        buffer = chunk_buffer(self.dtype, self.shape)
        if self.fd is None:
            mask, raw = self.ds.id.read_direct_chunk((i, *self.zeros), out=buffer)
            chunk = buffer[: len(raw)]
        else:
            if self._chunks is None:
                self._chunks = self._chunk_table()
            address, size, mask = (int(x) for x in self._chunks[i])
            if address < 0 or size > buffer.size:
                raise ValueError(f"frame {i} has no chunk" if address < 0 else f"damaged chunk of {size} bytes")
            got = os.preadv(self.fd, [memoryview(buffer)[:size]], address)
            if got != size:
                raise ValueError(f"truncated file: {got} of the chunk's {size} bytes")
            chunk = buffer[:size]
        if mask:  # the filter was skipped for this chunk: raw bytes
            return chunk.view(self.dtype).reshape(self.shape)
        return decompress_frame(chunk, self.dtype, self.shape)


def read_encoded(ds: h5py.Dataset) -> EncodedFrames | np.ndarray:
    """The whole frame dataset as its Blosc chunks, or decoded (:func:`read_frames`) if any
    chunk is not one (another filter, a skipped one)."""
    if not _is_blosc(ds):
        return ds[()]
    zeros = (0,) * (ds.ndim - 1)
    chunks = [ds.id.read_direct_chunk((i, *zeros)) for i in range(ds.shape[0])]
    if any(mask for mask, _ in chunks):
        return read_frames(ds)
    return EncodedFrames([bytes(raw) for _, raw in chunks])


def read_frames(ds: h5py.Dataset) -> np.ndarray:
    """The whole dataset, frame by frame."""
    if not _is_blosc(ds):
        return ds[()]
    out = np.empty(ds.shape, ds.dtype)
    frames = _Hdf5Frames(ds, True)
    for i in range(frames.count):
        out[i] = frames.read(i)
    return out


class _DirectChunks:
    """Writes frames of a Blosc-filtered dataset as raw chunks (h5py cannot run the filter)."""

    def __init__(self, ds: h5py.Dataset) -> None:
        self.ds = ds
        self.zeros = (0,) * (ds.ndim - 1)

    def __setitem__(self, key: slice, value: np.ndarray | EncodedFrames) -> None:
        for i, chunk in zip(range(*key.indices(self.ds.shape[0])), _chunks(value), strict=True):
            self.ds.id.write_direct_chunk((i, *self.zeros), chunk)


def _chunks(frames: np.ndarray | EncodedFrames) -> Iterator[bytes]:
    """Each frame's chunk: as it is, or encoded."""
    if isinstance(frames, EncodedFrames):
        yield from frames.chunks
    else:
        for frame in frames:
            yield compress_frame(frame)


class Hdf5Reader:
    def __init__(self, path: Path) -> None:
        try:
            self.f = h5py.File(path, "r")
        except OSError as exc:
            raise StoreError(f"{path}: cannot be read as HDF5 (truncated or not HDF5?): {one_line(exc)}") from None
        self.path = path
        self._frames: dict[str, _Hdf5Frames] = {}
        # Chunk addresses count from the superblock, which a user block would move. A file
        # object, not a bare descriptor: it is closed when the reader is collected, too.
        self._raw = open(path, "rb", buffering=0) if self.f.id.get_create_plist().get_userblock() == 0 else None
        self.fd = None if self._raw is None else self._raw.fileno()

    def attrs(self, group: str) -> dict[str, Any]:
        node = self.f[group] if group else self.f
        out = {}
        for k, v in node.attrs.items():
            if isinstance(v, bytes):
                v = v.decode()
            try:
                out[k] = json.loads(v) if isinstance(v, str) else v
            except ValueError:
                out[k] = v
        return out

    def groups(self, group: str) -> list[str]:
        node = self.f.get(group)
        return sorted(k for k, v in node.items() if isinstance(v, h5py.Group)) if node is not None else []

    def has(self, name: str) -> bool:
        return name in self.f

    def shape(self, name: str) -> tuple[int, ...]:
        return tuple(self.f[name].shape)

    def dtype(self, name: str) -> np.dtype:
        return self.f[name].dtype

    def read(self, name: str) -> np.ndarray:
        return read_frames(self.f[name])

    def frame(self, name: str, i: int) -> np.ndarray:
        frames = self._frames.get(name)
        if frames is None:
            frames = self._frames[name] = _Hdf5Frames(self.f[name], fd=self.fd)
        return frames.read(i)

    def close(self) -> None:
        self._frames.clear()
        self.f.close()
        if self._raw is not None:
            self._raw.close()
            self._raw, self.fd = None, None


# ---------------------------------------------------------------- zarr

def _blosc() -> Any:
    from zarr.codecs import BloscCodec

    return BloscCodec(cname=_CNAME.decode(), clevel=_CLEVEL, shuffle="shuffle")


class ZarrWriter:
    """Writes a new zarr v3 directory store."""

    def __init__(self, path: Path) -> None:
        import zarr

        self.path = path
        self.root = zarr.open_group(str(path), mode="w", zarr_format=3)

    def set_attrs(self, group: str, attrs: dict[str, Any]) -> None:
        node = self.root.require_group(group) if group else self.root
        node.attrs.update(json.loads(json.dumps(attrs, sort_keys=True)))

    def create_array(self, name: str, shape: tuple[int, ...], dtype: str, *, per_frame: bool) -> ArrayWriter:
        chunks = (1, *shape[1:]) if per_frame else tuple(max(1, s) for s in shape)
        array = self.root.create_array(
            name, shape=shape, dtype=dtype, chunks=chunks, compressors=[_blosc()], fill_value=0,
            config={"write_empty_chunks": True},
        )
        return _ZarrChunks(self.path / name, shape) if per_frame else array

    def sync(self) -> None:
        os.sync()

    def close(self) -> None:
        # kill -9 keeps the page cache; os.sync makes the many chunk files durable in one call.
        os.sync()


class _ZarrChunks:
    """Writes frames of a zarr array as its chunk files, encoded by :func:`compress_frame` (the
    array's Blosc codec decodes them, as every Blosc decoder reads the header)."""

    def __init__(self, directory: Path, shape: tuple[int, ...]) -> None:
        self.directory = directory
        self.count = shape[0]
        self.suffix = "/0" * (len(shape) - 1)

    def __setitem__(self, key: slice, value: np.ndarray | EncodedFrames) -> None:
        for i, chunk in zip(range(*key.indices(self.count)), _chunks(value), strict=True):
            path = Path(f"{self.directory}/c/{i}{self.suffix}")
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(chunk)


class ZarrReader:
    """Reads a zarr v3 store; single frames bypass zarr's per-call overhead (about 1 ms) by
    reading and decoding the chunk file directly when the array uses the codecs we write."""

    def __init__(self, path: Path) -> None:
        import zarr

        self.path = path
        try:
            self.root = zarr.open_group(str(path), mode="r", zarr_format=3)
        except Exception as exc:  # zarr raises several types for a missing or foreign tree
            raise StoreError(f"{path}: cannot be read as a zarr v3 store: {one_line(exc)}") from None
        self._arrays: dict[str, Any] = {}
        self._fast: dict[str, tuple[str, np.dtype, tuple[int, ...], int] | None] = {}

    def _array(self, name: str) -> Any:
        a = self._arrays.get(name)
        if a is None:
            a = self._arrays[name] = self.root[name]
        return a

    def attrs(self, group: str) -> dict[str, Any]:
        node = self.root[group] if group else self.root
        return dict(node.attrs)

    def groups(self, group: str) -> list[str]:
        try:
            node = self.root[group]
        except KeyError:
            return []
        return sorted(node.group_keys())

    def has(self, name: str) -> bool:
        try:
            self._array(name)
        except KeyError:
            return False
        return True

    def shape(self, name: str) -> tuple[int, ...]:
        return tuple(self._array(name).shape)

    def dtype(self, name: str) -> np.dtype:
        return np.dtype(self._array(name).dtype)

    def read(self, name: str) -> np.ndarray:
        return self._array(name)[...]

    def frame(self, name: str, i: int) -> np.ndarray:
        if name not in self._fast:
            self._fast[name] = self._fast_layout(name)
        fast = self._fast[name]
        if fast is None:
            return self._array(name)[i]
        directory, dtype, shape, count = fast
        if not 0 <= i < count:
            raise IndexError(f"frame {i} out of range for {name}")
        buffer = chunk_buffer(dtype, shape)
        try:
            with open(f"{directory}/c/{i}{'/0' * len(shape)}", "rb", buffering=0) as chunk:
                size = chunk.readinto(buffer)  # a longer, damaged file fails the header check
        except FileNotFoundError:
            return np.zeros(shape, dtype)  # zarr's meaning of a missing chunk: the fill value 0
        return decompress_frame(buffer[:size], dtype, shape)

    def _fast_layout(self, name: str) -> tuple[str, np.dtype, tuple[int, ...], int] | None:
        """The chunk directory, dtype, frame shape and frame count when the array is exactly what
        ZarrWriter writes (a reader's arrays do not change)."""
        meta = json.loads((self.path / name / "zarr.json").read_text())
        codecs = meta.get("codecs", [])
        sep = meta.get("chunk_key_encoding", {}).get("configuration", {}).get("separator", "/")
        chunks = meta.get("chunk_grid", {}).get("configuration", {}).get("chunk_shape")
        ok = (
            meta.get("chunk_key_encoding", {}).get("name") == "default" and sep == "/"
            and len(codecs) == 2 and codecs[0].get("name") == "bytes"
            and codecs[0].get("configuration", {}).get("endian", "little") == "little"
            and codecs[1].get("name") == "blosc"
            and chunks is not None and chunks[0] == 1 and list(chunks[1:]) == list(meta["shape"][1:])
            and meta.get("fill_value") == 0
        )
        if not ok:
            return None
        dtype = np.dtype(meta["data_type"]).newbyteorder("<")
        return str(self.path / name), dtype, tuple(chunks[1:]), int(meta["shape"][0])

    def close(self) -> None:
        self._arrays.clear()


def create_writer(path: Path, backend: str) -> WriteHandle:
    return Hdf5Writer(path) if backend == "hdf5" else ZarrWriter(path)


def open_reader(path: Path, backend: str) -> ReadHandle:
    return Hdf5Reader(path) if backend == "hdf5" else ZarrReader(path)
