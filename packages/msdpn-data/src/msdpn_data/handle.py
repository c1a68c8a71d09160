"""A dataset, resolved once: :class:`DatasetHandle`, what every run, evaluation and report takes.

A handle owns one :class:`~msdpn_data.store.Store`, opened on first use. The store reads its
per-frame metadata once and opens its file lazily in each process, so a handle pickled into
DataLoader workers (or inherited through ``fork``) gives each worker its own file handle and the
process that made it opens the store file once, however many views, evaluations and reports
read from it.
"""

from __future__ import annotations

import hashlib
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from msdpn_data.store import Store, open_store


class DatasetHandle:
    """A store and the facts about it that runs and reports need.

    Args:
        path: the store (HDF5 file or zarr directory).
        label: what the user called it (a catalogue name, e.g. ``"synthetic"``); default: the
            store's file name without its suffix. Output folders are named after it.
        store: the store, when the caller has it open already.

    Attributes:
        path, label: as given.
    """

    def __init__(self, path: str | Path, *, label: str | None = None, store: Store | None = None) -> None:
        self.path = Path(path)
        self.label = label or self.path.stem
        self._store = store

    @property
    def store(self) -> Store:
        """The store, opened on first use (raises the store's errors: missing, incomplete...)."""
        if self._store is None:
            self._store = open_store(self.path)
        return self._store

    @property
    def name(self) -> str:
        """The store's ``dataset`` attribute, e.g. ``"synthetic"`` or ``"kitti-raw"``."""
        return str(self.store.attrs["dataset"])

    @property
    def depth_units(self) -> str:
        """The unit metrics are reported in: ``"mm"`` (indoor) or ``"m"``."""
        return str(self.store.attrs["depth_units"])

    @property
    def depth_range(self) -> tuple[float, float]:
        """``(low, high)`` metres: the valid ground-truth range."""
        low, high = self.store.attrs["depth_range"]
        return float(low), float(high)

    @cached_property
    def split_sizes(self) -> dict[str, int]:
        """Frames per split, e.g. ``{"test": 100, "train": 600}``."""
        store = self.store
        return {name: int((store.table.split == name).sum()) for name in store.split_names}

    def served(self, split: str, include_flagged: bool = False) -> tuple[int, int]:
        """``(frames, flagged)``: how many frames of ``split`` a view serves, and how many it
        leaves out because the store flags them (scans with too few valid beams), unless
        ``include_flagged``."""
        table = self.store.table
        mine = table.split == split
        flagged = int(np.count_nonzero(mine & (table.flags != 0)))
        total = int(np.count_nonzero(mine))
        return (total, 0) if include_flagged else (total - flagged, flagged)

    @cached_property
    def identity(self) -> dict[str, Any]:
        """What makes the store's content unique: name, frames, splits, a hash of every frame's
        checksum, and the flag threshold and flags (which decide the frames a view serves); a
        cache keyed on it survives a move but not a change of the data."""
        store = self.store
        digest = hashlib.sha256()
        for name in sorted(store.sequences):
            digest.update(name.encode())
            digest.update(store.checksums(name).tobytes())
        flags = hashlib.sha256(np.ascontiguousarray(store.table.flags).tobytes()).hexdigest()[:16]
        return {"dataset": store.attrs["dataset"], "frames": len(store), "splits": list(store.split_names),
                "content": digest.hexdigest()[:16], "min_valid_beams": int(store.attrs["min_valid_beams"]),
                "flags": flags}

    def close(self) -> None:
        """Close the store's file in this process (the next use opens it again)."""
        if self._store is not None:
            self._store.close()

    def __enter__(self) -> DatasetHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"DatasetHandle({str(self.path)!r}, label={self.label!r})"
