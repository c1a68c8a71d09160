"""The backends a store can be kept in, by name, and the small interface they share.

Both hold the same tree: root attributes, and one group per sequence under ``sequences/`` with
the arrays of :mod:`msdpn_data.store.schema`, whose frame chunks are the same bytes in both
(:mod:`~msdpn_data.store.codec`). :data:`BACKENDS` maps each name to its :class:`Backend`: the
suffixes that select it, and how to write and read it (:mod:`~msdpn_data.store.hdf5`,
:mod:`~msdpn_data.store.zarr`). A new backend is one more entry.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from msdpn_data.store.codec import BLOSC, EncodedFrames
from msdpn_data.store.errors import StoreError
from msdpn_data.store.hdf5 import Hdf5Reader, Hdf5Writer
from msdpn_data.store.zarr import ZarrReader, ZarrWriter


class ArrayWriter(Protocol):
    def __setitem__(self, key: slice, value: np.ndarray | EncodedFrames) -> None: ...


class WriteHandle(Protocol):
    """A new store being written: attributes by group (``""`` is the root), and arrays."""

    def set_attrs(self, group: str, attrs: dict[str, Any]) -> None: ...
    def create_array(self, name: str, shape: tuple[int, ...], dtype: str, *, per_frame: bool) -> ArrayWriter: ...
    def sync(self, durable: bool = True) -> None: ...
    def close(self) -> None: ...


class ReadHandle(Protocol):
    """A store opened for reading: attributes, groups, whole arrays and single frames.

    ``check_layout`` raises StoreError if the store holds anything that reads from outside it
    (another file, a link); ``has`` is true for arrays only; ``chunk_counts`` is the number of
    chunks an array's shape declares and the number the store holds, from metadata alone.
    """

    def check_layout(self) -> None: ...
    def attrs(self, group: str) -> dict[str, Any]: ...
    def groups(self, group: str) -> list[str]: ...
    def has(self, name: str) -> bool: ...
    def shape(self, name: str) -> tuple[int, ...]: ...
    def dtype(self, name: str) -> np.dtype: ...
    def chunk_counts(self, name: str) -> tuple[int, int]: ...
    def read(self, name: str) -> np.ndarray: ...
    def frame(self, name: str, i: int) -> np.ndarray: ...
    def close(self) -> None: ...


@dataclass(frozen=True)
class Backend:
    """One way of keeping a store on disk.

    Attributes:
        name: what ``backend=`` and ``--backend`` say, and the store records.
        suffixes: the path suffixes that select it; the first names the files msdpn creates.
        directory: a store is a directory, so a suffix-less directory is this backend.
        writer: ``writer(path, codec)`` starts a new store at ``path`` whose frames are in
            ``codec`` (:data:`~msdpn_data.store.codec.CODECS`).
        reader: ``reader(path)`` opens one (raising ``StoreError`` if it cannot).
    """

    name: str
    suffixes: tuple[str, ...]
    directory: bool
    writer: Callable[[Path, str], WriteHandle]
    reader: Callable[[Path], ReadHandle]

    @property
    def suffix(self) -> str:
        return self.suffixes[0]


BACKENDS: dict[str, Backend] = {b.name: b for b in (
    Backend("hdf5", (".h5", ".hdf5"), directory=False, writer=Hdf5Writer, reader=Hdf5Reader),
    Backend("zarr", (".zarr",), directory=True, writer=ZarrWriter, reader=ZarrReader),
)}
#: The backend of a path that neither a suffix nor a directory on disk decides.
DEFAULT = "hdf5"


def backend_for(path: Path, backend: str | None = None) -> str:
    """The backend's name: the explicit ``backend``, else the one ``path``'s suffix selects, else
    from what is on disk (a directory), else :data:`DEFAULT`."""
    if backend is not None:
        if backend not in BACKENDS:
            raise StoreError(f"{path}: unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
        return backend
    suffix = path.suffix.lower()
    by_suffix = next((b.name for b in BACKENDS.values() if suffix in b.suffixes), None)
    if by_suffix is not None:
        return by_suffix
    if path.is_dir():
        return next(b.name for b in BACKENDS.values() if b.directory)
    return DEFAULT


def create_writer(path: Path, backend: str, codec: str = BLOSC) -> WriteHandle:
    """A new store of ``backend`` at ``path``, its frames in ``codec``."""
    return BACKENDS[backend].writer(path, codec)


def open_reader(path: Path, backend: str) -> ReadHandle:
    """The store of ``backend`` at ``path``, for reading."""
    return BACKENDS[backend].reader(path)
