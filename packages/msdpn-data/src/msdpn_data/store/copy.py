"""``copy_store``: the same store in the other backend (or the same one), content identical; and
the two steps it shares with :mod:`~msdpn_data.store.merge`: a plan that writes a stored sequence
again, and writing a new store atomically."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.errors import DiskFullError

from msdpn_data.store import schema, sidecar
from msdpn_data.store.assemble import FrameBlock, SequencePlan, write_store
from msdpn_data.store.backends import BACKENDS, backend_for
from msdpn_data.store.codec import BLOSC, CODECS
from msdpn_data.store.errors import StoreError
from msdpn_data.store.reader import Store, open_store

_BLOCK = 64


def copy_store(src: str | Path, dst: str | Path, *, backend: str | None = None, codec: str = BLOSC) -> Path:
    """Copy the complete store ``src`` to a new store ``dst`` (backend from its suffix or
    ``backend``): every array and attribute is the same. The frames' chunks are in ``codec``:
    ``"blosc"``, every store's own, or ``"gzip"``, which any HDF5 or zarr reader decodes with
    nothing added (:data:`~msdpn_data.store.codec.CODECS`). ``dst`` appears atomically
    (:func:`write_new_store`)."""
    src, dst = Path(src), Path(dst)
    kind = backend_for(dst, backend)
    if codec not in CODECS:
        raise StoreError(f"{dst}: unknown codec {codec!r}; use one of {', '.join(CODECS)}")
    with open_store(src) as store:
        write_new_store(dst, kind, dict(store.attrs_all), [store_plan(store, name) for name in store.sequences],
                        codec)
    return dst


def check_new_store(dst: Path) -> None:
    """Refuse to write a new store over an existing one, or over an unfinished conversion."""
    if dst.exists():
        raise StoreError(f"{dst}: already exists; write the new store elsewhere or delete it")
    partial = sidecar.partial_dir(dst)
    if (partial / sidecar.MANIFEST).exists():
        raise StoreError(f"{dst}: {partial} holds an unfinished conversion into it; "
                         f"finish or delete it first")


def write_new_store(dst: Path, backend: str, root_attrs: dict[str, Any], plans: list[SequencePlan],
                    codec: str = BLOSC) -> None:
    """:func:`~msdpn_data.store.assemble.write_store` at ``dst`` (refused by
    :func:`check_new_store`), atomically: the store is written inside ``dst.partial/`` and renamed
    into place, and a failure leaves nothing behind."""
    check_new_store(dst)
    partial = sidecar.partial_dir(dst)
    if partial.exists():  # left by a copy or merge that was killed
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    tmp = partial / ("new" + BACKENDS[backend].suffix)
    try:
        write_store(tmp, backend, root_attrs, plans, codec)
    except DiskFullError as exc:
        shutil.rmtree(partial)
        raise exc.adding(held=f"nothing of {dst} is left (a new store appears whole or not at all)") from exc
    except BaseException:
        shutil.rmtree(partial)
        raise
    tmp.replace(dst)
    sidecar.fsync_dir(dst.parent)
    shutil.rmtree(partial)


def store_plan(store: Store, name: str) -> SequencePlan:
    """The plan that writes sequence ``name`` of ``store`` again, frame for frame."""
    h = store._reader()
    info = store.sequences[name]
    group = f"sequences/{name}"
    attrs = h.attrs(group)
    n = info.num_frames
    ranges_shape = h.shape(f"{group}/scan_ranges")
    first = int(store.indices(sequence=name)[0]) if n else 0

    def frames(array: str, a: int, b: int) -> np.ndarray:
        # through the Store, so that a damaged chunk is a StoreError naming the frame
        return np.stack([store._frame_array(group, array, j, first + j) for j in range(a, b)])

    lidar = info.lidar
    lidar_arrays = [] if lidar is None else ["lidar_depth"] + (["lidar_ring"] if lidar["rings"] else [])

    def blocks() -> Iterator[FrameBlock]:
        beams, params = store.scan_meta(name)
        checksum, lidar_checksum = store.checksums(name), store.lidar_checksums(name)
        for a in range(0, n, _BLOCK):
            b = min(n, a + _BLOCK)
            idx = range(first + a, first + b)
            block = FrameBlock(
                rgb=frames("rgb", a, b), depth=frames("depth", a, b), ranges=frames("scan_ranges", a, b),
                beams=beams[a:b], params=params[a:b],
                timestamp=store.table.timestamp[first + a: first + b],
                split=[store.table.split[i] for i in idx], key=[store.table.key[i] for i in idx],
                checksum=checksum[a:b],
                **{f: frames(f, a, b) for f in lidar_arrays},
                lidar_checksum=None if lidar_checksum is None else lidar_checksum[a:b],
            )
            _check_checksums(store, name, block, first + a)
            yield block

    return SequencePlan(name=name, attrs={k: v for k, v in attrs.items() if k != "num_frames"},
                        num_frames=n, height=info.camera.height, width=info.camera.width,
                        beams_max=ranges_shape[1], blocks=blocks)


def _check_checksums(store: Store, name: str, block: FrameBlock, start: int) -> None:
    """Refuse frames (``start`` is the first one's index) that differ from their CRCs: a damaged
    or altered store is not passed on as sound."""
    for j, key in enumerate(block.key):
        bad = schema.mismatched_parts(block.checksum[j], block.rgb[j], block.depth[j],
                                      block.ranges[j][: block.beams[j]], block.params[j],
                                      float(block.timestamp[j]), block.split[j], key)
        if block.lidar_checksum is not None:
            ring = block.lidar_ring[j] if block.lidar_ring is not None else None
            if schema.lidar_checksum(block.lidar_depth[j], ring) != block.lidar_checksum[j]:
                bad.append("lidar")
        if bad:
            raise StoreError(f"{store.path}: frame {start + j} ({name}/{key}): checksum mismatch in "
                             f"{', '.join(bad)}; a damaged store is not copied (msdpn-data verify "
                             f"lists every problem)")
