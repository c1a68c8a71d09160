"""``copy_store``: the same store in the other backend (or the same one), content identical."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from msdpn_data.store import staging
from msdpn_data.store.assemble import FrameBlock, SequencePlan, write_store
from msdpn_data.store.backends import backend_for
from msdpn_data.store.errors import StoreError
from msdpn_data.store.reader import Store, open_store

_BLOCK = 64


def copy_store(src: str | Path, dst: str | Path, *, backend: str | None = None) -> Path:
    """Copy the complete store ``src`` to a new store ``dst`` (backend from its suffix or
    ``backend``): every array and attribute is the same (and so is the chunk codec). ``dst`` appears
    atomically (written as ``dst.partial/`` first)."""
    src, dst = Path(src), Path(dst)
    if dst.exists():
        raise StoreError(f"{dst}: already exists; copy_store writes a new store")
    kind = backend_for(dst, backend)
    partial = staging.partial_dir(dst)
    with open_store(src) as store:
        if partial.exists():
            shutil.rmtree(partial)
        partial.mkdir(parents=True)
        tmp = partial / ("copy.zarr" if kind == "zarr" else "copy.h5")
        try:
            write_store(tmp, kind, dict(store.attrs_all), [_plan(store, name) for name in store.sequences])
        except BaseException:
            shutil.rmtree(partial)
            raise
    tmp.replace(dst)
    staging.fsync_dir(dst.parent)
    shutil.rmtree(partial)
    return dst


def _plan(store: Store, name: str) -> SequencePlan:
    h = store._reader()
    info = store.sequences[name]
    group = f"sequences/{name}"
    attrs = h.attrs(group)
    n = info.num_frames
    ranges_shape = h.shape(f"{group}/scan_ranges")
    first = int(store.indices(sequence=name)[0]) if n else 0

    def blocks() -> Iterator[FrameBlock]:
        beams, params = store.scan_meta(name)
        checksum = store.checksums(name)
        for a in range(0, n, _BLOCK):
            b = min(n, a + _BLOCK)
            idx = range(first + a, first + b)
            yield FrameBlock(
                rgb=np.stack([h.frame(f"{group}/rgb", j) for j in range(a, b)]),
                depth=np.stack([h.frame(f"{group}/depth", j) for j in range(a, b)]),
                ranges=np.stack([h.frame(f"{group}/scan_ranges", j) for j in range(a, b)]),
                beams=beams[a:b], params=params[a:b],
                timestamp=store.table.timestamp[first + a: first + b],
                split=[store.table.split[i] for i in idx], key=[store.table.key[i] for i in idx],
                checksum=checksum[a:b],
            )

    return SequencePlan(name=name, attrs={k: v for k, v in attrs.items() if k != "num_frames"},
                        num_frames=n, height=info.camera.height, width=info.camera.width,
                        beams_max=ranges_shape[1], blocks=blocks)
