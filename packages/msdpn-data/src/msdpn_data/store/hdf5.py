"""The HDF5 backend: a store in one file, through h5py.

Attributes are native HDF5 attributes where a value is a string, a number, a boolean or a flat
list of numbers or of strings, so that any HDF5 tool shows them as they are; any other value (a
mapping, a nested list, an empty or mixed list, ``null``) is kept as its JSON text under the
name with :data:`JSON_SUFFIX` appended (``options.json``). :func:`write_attrs` and
:func:`read_attrs` are the two directions, and the values read back are those written (the zarr
backend keeps the same values as JSON natively).

Frame arrays are chunked one frame per chunk. With the ``blosc`` codec (the default) they use the
registered Blosc filter (id 32001, readable elsewhere with hdf5plugin), written and read as raw
chunks (``write_direct_chunk``, ``os.preadv``) in the store's codec (:mod:`~msdpn_data.store.codec`)
because h5py's own LZF decodes at about 150 MB/s here, too slow for the loader. With ``gzip``
they use HDF5's built-in deflate filter, which every HDF5 reader has (HDFView, MATLAB, plain
h5py), and go through HDF5's own pipeline. Metadata arrays are contiguous and uncompressed. The
batch files of a conversion in progress are HDF5 files of the same frame datasets
(:mod:`~msdpn_data.store.sidecar`).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from msdpn_core.errors import one_line

from msdpn_data.store.codec import (
    BLOSC,
    CLEVEL,
    GZIP_LEVEL,
    LZ4_CODE,
    SHUFFLE,
    EncodedFrames,
    chunk_buffer,
    decoded,
    decompress_frame,
    frame_chunks,
)
from msdpn_data.store.errors import StoreError

#: HDF5's registered filter id of Blosc. Its parameters: filter revision 2, Blosc format 2,
#: then typesize, chunk bytes, level, shuffle and compressor code (:mod:`~msdpn_data.store.codec`).
BLOSC_FILTER = 32001
#: Appended to the name of an attribute kept as JSON text (a value no native attribute holds).
JSON_SUFFIX = ".json"
_INT64 = (-(2**63), 2**63 - 1)


def write_attrs(node: h5py.Group | h5py.Dataset, attrs: dict[str, Any]) -> None:
    """Set ``attrs`` (JSON values) on ``node``: natively where :func:`_native` can, else as JSON
    text under ``name + JSON_SUFFIX``; either replaces the other form of the same name."""
    for k, v in sorted(attrs.items()):  # sorted: the file's bytes must not depend on dict order
        native = _native(v)
        stale = k + JSON_SUFFIX if native is not None else k
        if stale in node.attrs:
            del node.attrs[stale]
        if native is None:
            node.attrs[k + JSON_SUFFIX] = json.dumps(v, sort_keys=True, separators=(",", ":"))
        else:
            node.attrs[k] = native


def _native(value: Any) -> Any:
    """``value`` as an HDF5 attribute that reads back as exactly ``value``, or ``None``: strings
    (UTF-8), booleans (h5py's enum), 64-bit integers, doubles, and non-empty flat lists of one
    of those kinds but booleans (one array each)."""
    if isinstance(value, (str, bool, float)):
        return np.bool_(value) if isinstance(value, bool) else value
    if isinstance(value, int):
        return np.int64(value) if _INT64[0] <= value <= _INT64[1] else None
    if not isinstance(value, list) or not value:
        return None
    if all(isinstance(v, str) for v in value):
        return np.array(value, dtype=h5py.string_dtype())
    if all(isinstance(v, float) for v in value):
        return np.array(value, np.float64)
    if all(isinstance(v, int) and not isinstance(v, bool) and _INT64[0] <= v <= _INT64[1] for v in value):
        return np.array(value, np.int64)
    return None


def read_attrs(node: h5py.Group | h5py.Dataset) -> dict[str, Any]:
    """The attributes :func:`write_attrs` set, as the JSON values given (names without the
    suffix)."""
    out: dict[str, Any] = {}
    for k, v in node.attrs.items():
        if k.endswith(JSON_SUFFIX):
            out[k.removesuffix(JSON_SUFFIX)] = json.loads(_python(v))
        else:
            out[k] = _python(v)
    return out


def _python(value: Any) -> Any:
    """An attribute value h5py read, as plain Python (numpy scalars and arrays, bytes)."""
    if isinstance(value, np.ndarray):
        return [_python(v) for v in value.tolist()]
    if isinstance(value, bytes):
        return value.decode()
    return value.item() if isinstance(value, np.generic) else value


class Hdf5Writer:
    """Writes a new HDF5 store file with frame chunks in ``codec`` (``"blosc"`` or
    ``"gzip"``); ``close`` flushes and fsyncs it."""

    def __init__(self, path: Path, codec: str = BLOSC) -> None:
        self.path = path
        self.codec = codec
        # No chunk cache: each frame's chunk is written once, at once. A cache would hold gzip
        # chunks back, and after a failed write HDF5 retries flushing them while h5py frees the
        # objects, which on a full disk ended the process (a segmentation fault).
        self.f = h5py.File(path, "w", track_order=False, rdcc_nbytes=0)

    def set_attrs(self, group: str, attrs: dict[str, Any]) -> None:
        write_attrs(self.f.require_group(group) if group else self.f, attrs)

    def create_array(self, name: str, shape: tuple[int, ...], dtype: str, *,
                     per_frame: bool) -> h5py.Dataset | _DirectChunks | _PipelineFrames:
        if not per_frame:
            return self.f.create_dataset(name, shape=shape, dtype=dtype, track_times=False)
        return create_frame_dataset(self.f, name, shape, dtype, self.codec)

    def sync(self, durable: bool = True) -> None:
        """Flush what is written so far to the file, and with ``durable`` to the disk (the
        writes' own cost is then spread out)."""
        self.f.flush()
        if durable:
            with open(self.path, "rb") as fh:
                os.fsync(fh.fileno())

    def close(self) -> None:
        self.f.close()
        with open(self.path, "rb+") as fh:
            os.fsync(fh.fileno())


def create_frame_dataset(group: h5py.Group, name: str, shape: tuple[int, ...], dtype: Any,
                         codec: str = BLOSC) -> _DirectChunks | _PipelineFrames:
    """An HDF5 dataset of frames, one chunk per frame: Blosc-filtered chunks written as raw
    chunks, or gzip-filtered ones written through HDF5's pipeline."""
    dt = np.dtype(dtype)
    if codec == BLOSC:
        compression: Any = BLOSC_FILTER
        opts: Any = (2, 2, dt.itemsize, int(np.prod(shape[1:])) * dt.itemsize, CLEVEL, SHUFFLE, LZ4_CODE)
    else:
        compression, opts = "gzip", GZIP_LEVEL
    ds = group.create_dataset(
        name, shape=shape, dtype=dt, chunks=(1, *shape[1:]), compression=compression,
        compression_opts=opts, allow_unknown_filter=codec == BLOSC, track_times=False,
        maxshape=(None, *shape[1:]) if shape[0] == 0 else None,
    )
    return _DirectChunks(ds) if codec == BLOSC else _PipelineFrames(ds)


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
        if not self.blosc:
            _load_plugins(ds)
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


def _load_plugins(ds: h5py.Dataset) -> None:
    """Register hdf5plugin's filters when ``ds`` uses one this HDF5 lacks (a store repacked
    with Zstd, say); gzip, shuffle and the like are built in and need nothing."""
    plist = ds.id.get_create_plist()
    if any(not h5py.h5z.filter_avail(plist.get_filter(k)[0]) for k in range(plist.get_nfilters())):
        import hdf5plugin  # noqa: F401 - importing registers the filters with HDF5


def read_encoded(ds: h5py.Dataset) -> EncodedFrames | np.ndarray:
    """The whole frame dataset as its Blosc chunks, or decoded (:func:`read_frames`) if any
    chunk is not one (another filter, a skipped one)."""
    if not _is_blosc(ds):
        return read_frames(ds)
    zeros = (0,) * (ds.ndim - 1)
    chunks = [ds.id.read_direct_chunk((i, *zeros)) for i in range(ds.shape[0])]
    if any(mask for mask, _ in chunks):
        return read_frames(ds)
    return EncodedFrames([bytes(raw) for _, raw in chunks])


def read_frames(ds: h5py.Dataset) -> np.ndarray:
    """The whole dataset, frame by frame."""
    if not _is_blosc(ds):
        _load_plugins(ds)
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
        for i, chunk in zip(range(*key.indices(self.ds.shape[0])), frame_chunks(value), strict=True):
            self.ds.id.write_direct_chunk((i, *self.zeros), chunk)


class _PipelineFrames:
    """Writes frames of a dataset whose filter HDF5 runs itself (gzip)."""

    def __init__(self, ds: h5py.Dataset) -> None:
        self.ds = ds

    def __setitem__(self, key: slice, value: np.ndarray | EncodedFrames) -> None:
        self.ds[key] = decoded(value, self.ds.dtype, self.ds.shape[1:])


class Hdf5Reader:
    """Reads an HDF5 store file (see :class:`~msdpn_data.store.backends.ReadHandle`)."""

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

    def check_layout(self) -> None:
        """Refuse external links, external storage and virtual datasets: each reads another file,
        so a received store would show a local file's bytes as its own (and copy them on)."""
        problem = self.f.visititems_links(self._foreign)  # stops at the first (h5py cannot raise through it)
        if problem is not None:
            raise StoreError(f"{self.path}: {problem}; a store keeps everything in its own file")

    def _foreign(self, name: str, link: Any) -> str | None:
        """What makes the link ``name`` read outside the file, or None."""
        if isinstance(link, h5py.ExternalLink):
            return f"{name} is an external link to {link.filename}"
        if isinstance(link, h5py.SoftLink):
            return None  # a name for another object of this file, itself visited
        if not isinstance(link, h5py.HardLink):
            return f"{name} is a {type(link).__name__}"
        node = self.f[name]
        if not isinstance(node, h5py.Dataset):
            return None
        plist = node.id.get_create_plist()
        if plist.get_layout() == h5py.h5d.VIRTUAL:
            return f"{name} is a virtual dataset, whose data may come from other files"
        if plist.get_external_count():
            return f"{name} keeps its data in the external file {plist.get_external(0)[0].decode(errors='replace')!r}"
        return None

    def attrs(self, group: str) -> dict[str, Any]:
        return read_attrs(self.f[group] if group else self.f)

    def groups(self, group: str) -> list[str]:
        node = self.f.get(group)
        return sorted(k for k, v in node.items() if isinstance(v, h5py.Group)) if node is not None else []

    def has(self, name: str) -> bool:
        return isinstance(self.f.get(name), h5py.Dataset)

    def chunk_counts(self, name: str) -> tuple[int, int]:
        ds = self.f[name]
        if ds.chunks is None:  # contiguous or compact: one block, stored whole or not at all
            whole = int(ds.nbytes > 0)
            return whole, whole if ds.id.get_storage_size() >= ds.nbytes else 0
        grid = math.prod(-(-size // chunk) for size, chunk in zip(ds.shape, ds.chunks, strict=True))
        return grid, ds.id.get_num_chunks()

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
