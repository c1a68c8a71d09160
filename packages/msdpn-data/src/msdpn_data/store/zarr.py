"""The zarr backend: a store as a zarr v3 directory tree.

Attributes are kept natively in ``zarr.json``. Frame arrays are chunked one frame per chunk with
zarr's Blosc codec, and their chunk files are written and read directly in the store's codec
(:mod:`~msdpn_data.store.codec`; every Blosc decoder reads its header), which also bypasses
zarr's per-call overhead (about 1 ms). Metadata arrays are one compressed chunk each. A store
written with the ``gzip`` codec uses zarr's gzip codec for every array, through zarr itself.

``zarr`` is imported when a zarr store is opened, not with this module: the import takes about
0.4 s, which an HDF5-only run and the command line's ``--help`` need not pay.
"""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.errors import one_line

from msdpn_data.store.codec import (
    BLOSC,
    CLEVEL,
    CNAME,
    GZIP_LEVEL,
    EncodedFrames,
    chunk_buffer,
    decoded,
    decompress_frame,
    frame_chunks,
)
from msdpn_data.store.errors import StoreError


def _compressor(codec: str) -> Any:
    from zarr.codecs import BloscCodec, GzipCodec

    if codec == BLOSC:
        return BloscCodec(cname=CNAME.decode(), clevel=CLEVEL, shuffle="shuffle")
    return GzipCodec(level=GZIP_LEVEL)


class ZarrWriter:
    """Writes a new zarr v3 directory store, its arrays in ``codec`` (``"blosc"`` or
    ``"gzip"``)."""

    def __init__(self, path: Path, codec: str = BLOSC) -> None:
        import zarr

        self.path = path
        self.codec = codec
        self.root = zarr.open_group(str(path), mode="w", zarr_format=3)

    def set_attrs(self, group: str, attrs: dict[str, Any]) -> None:
        node = self.root.require_group(group) if group else self.root
        node.attrs.update(json.loads(json.dumps(attrs, sort_keys=True)))

    def create_array(self, name: str, shape: tuple[int, ...], dtype: str, *, per_frame: bool) -> Any:
        chunks = (1, *shape[1:]) if per_frame else tuple(max(1, s) for s in shape)
        array = self.root.create_array(
            name, shape=shape, dtype=dtype, chunks=chunks, compressors=[_compressor(self.codec)], fill_value=0,
            config={"write_empty_chunks": True},
        )
        if not per_frame:
            return array
        return _ZarrChunks(self.path / name, shape) if self.codec == BLOSC else _ZarrFrames(array)

    def sync(self, durable: bool = True) -> None:
        """Make what is written so far durable, if ``durable`` (each chunk is a file of its own,
        written at once)."""
        if durable:
            os.sync()

    def close(self) -> None:
        # kill -9 keeps the page cache; os.sync makes the many chunk files durable in one call.
        os.sync()


class _ZarrChunks:
    """Writes frames of a zarr array as its chunk files, encoded by
    :func:`~msdpn_data.store.codec.compress_frame` (the array's Blosc codec decodes them)."""

    def __init__(self, directory: Path, shape: tuple[int, ...]) -> None:
        self.directory = directory
        self.count = shape[0]
        self.suffix = "/0" * (len(shape) - 1)

    def __setitem__(self, key: slice, value: np.ndarray | EncodedFrames) -> None:
        for i, chunk in zip(range(*key.indices(self.count)), frame_chunks(value), strict=True):
            path = Path(f"{self.directory}/c/{i}{self.suffix}")
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(chunk)


class _ZarrFrames:
    """Writes frames of a zarr array through zarr, which runs its codec (gzip)."""

    def __init__(self, array: Any) -> None:
        self.array = array

    def __setitem__(self, key: slice, value: np.ndarray | EncodedFrames) -> None:
        self.array[key] = decoded(value, np.dtype(self.array.dtype), tuple(self.array.shape[1:]))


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
        self._rows: dict[str, int] | None = None  # chunk rows of each array (_walk)

    def _array(self, name: str) -> Any:
        a = self._arrays.get(name)
        if a is None:
            import zarr

            a = self.root[name]
            if not isinstance(a, zarr.Array):
                raise KeyError(name)  # a group
            self._arrays[name] = a
        return a

    def check_layout(self) -> None:
        """Refuse symbolic links and special files: zarr would follow them out of the store, so a
        received store could show a local file's bytes as its own.

        Every directory is looked at but the chunk rows of an array of many (its frames, one
        directory each: a full pass would cost seconds on a large store); their names are, and
        :meth:`frame` opens each chunk file without following a link. ``copy`` and ``merge``
        also check every frame's CRCs."""
        self._walk()

    def _walk(self) -> dict[str, int]:
        """The number of chunk rows (entries of ``c/``) of each array, by its path."""
        if self._rows is not None:
            return self._rows
        rows: dict[str, int] = {}
        todo = [""]
        while todo:
            rel = todo.pop()
            entries = self._entries(rel)
            node = any(e.name == "zarr.json" for e in entries)
            for e in entries:
                if not e.is_dir(follow_symlinks=False):
                    continue
                sub = f"{rel}/{e.name}" if rel else e.name
                if not (node and e.name == "c"):
                    todo.append(sub)
                    continue
                chunks = self._entries(sub)  # an array's chunks: one entry per row of them
                rows[rel] = len(chunks)
                if len(chunks) == 1:  # an array read whole: its one chunk is looked at too
                    todo += [f"{sub}/{c.name}" for c in chunks if c.is_dir(follow_symlinks=False)]
        self._rows = rows
        return rows

    def _entries(self, rel: str) -> list[os.DirEntry]:
        """The entries of directory ``rel``; StoreError for a link or a special file."""
        with os.scandir(self.path / rel) as it:
            entries = list(it)
        for e in entries:
            name = f"{rel}/{e.name}" if rel else e.name
            if e.is_symlink():
                raise StoreError(f"{self.path}: {name} is a symbolic link (to {os.readlink(e.path)}), "
                                 f"which could read outside the store; a store holds none")
            if not (e.is_dir(follow_symlinks=False) or e.is_file(follow_symlinks=False)):
                raise StoreError(f"{self.path}: {name} is not a regular file; a store holds none")
        return entries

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

    def chunk_counts(self, name: str) -> tuple[int, int]:
        """Rows of chunks along the first axis: declared, and those ``c/`` holds (the layout
        msdpn writes); for another layout, chunks as zarr counts them (listing them all)."""
        a = self._array(name)
        rows = getattr(a.metadata.chunk_grid, "chunk_shape", None)  # a regular grid's
        encoding = a.metadata.chunk_key_encoding
        if rows and encoding.name == "default" and getattr(encoding, "separator", "") == "/":
            return -(-a.shape[0] // rows[0]), self._walk().get(name, 0)
        return a.nchunks, a.nchunks_initialized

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
        path = f"{directory}/c/{i}{'/0' * len(shape)}"
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)  # check_layout: not out of the store
        except FileNotFoundError:
            return np.zeros(shape, dtype)  # zarr's meaning of a missing chunk: the fill value 0
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise StoreError(f"{path} is a symbolic link, which could read outside the store; a "
                                 f"store holds none") from None
            raise
        with open(fd, "rb", buffering=0) as chunk:
            size = chunk.readinto(buffer)  # a longer, damaged file fails the header check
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
