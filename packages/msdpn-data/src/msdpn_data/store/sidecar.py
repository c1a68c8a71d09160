"""The sidecar directory ``PATH.partial/`` where a conversion in progress keeps its work.

Every file in it appears atomically: written under a ``.tmp`` name, fsynced, then renamed
(``os.replace``) and the directory fsynced. So after a kill at any instant the directory holds
``manifest.json`` (the run's settings and sequences) and whole ``batch-NNNNNN.h5`` files, each a
committed run of frames of one sequence (frame arrays coded as in the store), plus perhaps stray
``.tmp`` files that are discarded: batches written but not yet committed, by the writer or by
the workers of a parallel conversion (:mod:`msdpn_data.store.batching`). The writer holds
``lock`` while it writes, so that a second one is refused.
"""

from __future__ import annotations

import fcntl
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
from msdpn_core.atomic import fsync_dir, fsync_file
from msdpn_core.errors import writing

from msdpn_data.store.assemble import FrameBlock
from msdpn_data.store.errors import StoreError
from msdpn_data.store.hdf5 import (
    create_frame_dataset,
    read_attrs,
    read_encoded,
    read_frames,
    write_attrs,
)
from msdpn_data.store.schema import canonical_json

MANIFEST = "manifest.json"
BATCH_GLOB = "batch-*.h5"
#: Bytes a batch file being made in memory grows by.
BLOCK_SIZE = 4 << 20


def partial_dir(path: Path) -> Path:
    """The sidecar directory of the store at ``path``."""
    return path.with_name(path.name + ".partial")


def lock(path: Path) -> int:
    """Hold an exclusive lock on ``PATH.partial/lock`` for the store at ``path``; returns the
    descriptor to close. The kernel drops the lock when the process dies, even by ``kill -9``."""
    partial = partial_dir(path)
    fd = os.open(partial / "lock", os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise StoreError(f"{path}: another process is writing this store right now "
                         f"(it holds {partial / 'lock'})") from None
    return fd


def _rename(tmp: Path, final: Path) -> None:
    """Rename a written and fsynced ``tmp`` to ``final`` and make the rename durable."""
    os.replace(tmp, final)
    fsync_dir(final.parent)


def write_manifest(directory: Path, manifest: dict[str, Any]) -> None:
    """Replace ``manifest.json`` in one step (a full disk leaves the previous one, and no
    ``.tmp``); the rename is :func:`_rename`, as a batch's commit is."""
    final, tmp = directory / MANIFEST, directory / (MANIFEST + ".tmp")
    try:
        with writing(final):
            tmp.write_text(canonical_json(manifest))
            fsync_file(tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _rename(tmp, final)


def read_manifest(directory: Path) -> dict[str, Any]:
    path = directory / MANIFEST
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise StoreError(f"{path}: unreadable manifest of an unfinished store ({exc}); "
                         f"delete {directory} to start over") from None


def remove_stray_tmp(directory: Path) -> None:
    for tmp in directory.glob("*.tmp"):
        tmp.unlink()


def batch_path(directory: Path, number: int) -> Path:
    return directory / f"batch-{number:06d}.h5"


def held(directory: Path, batches: list[BatchIndex]) -> str:
    """What the committed ``batches`` hold, for a message: frames and bytes on disk."""
    size = sum(b.path.stat().st_size for b in batches if b.path.exists())
    frames = sum(len(b.key) for b in batches)
    return f"the store holds {frames} frame{'s' * (frames != 1)} so far ({size / 1e6:.1f} MB committed in {directory}), kept for the resume"


def write_batch_file(tmp: Path, sequence: str, block: FrameBlock) -> None:
    """Write one block of frames of ``sequence`` as a batch file at ``tmp`` (a ``*.tmp`` name in
    the sidecar) and fsync it, ready for :func:`commit_batch`.

    The file is made in memory (HDF5's core driver) and written out in one plain write: a full
    disk is then an ``OSError`` of that write, and HDF5 holds no half-written file that it would
    try to flush again as its objects are freed (h5py's "Exception ignored" tracebacks, then a
    segmentation fault at exit). A batch holds at most
    :data:`~msdpn_data.store.batching.BUFFER_BYTES` of frames, so the memory it takes is bounded.
    """
    with h5py.File(tmp.name, "w", driver="core", backing_store=False, block_size=BLOCK_SIZE) as f:
        write_attrs(f, {"sequence": sequence, "key": block.key, "split": block.split})
        for name in ("rgb", "depth", "ranges", "lidar_depth", "lidar_ring"):
            a = getattr(block, name)
            if a is not None:
                create_frame_dataset(f, name, a.shape, a.dtype)[:] = a
        for name in ("beams", "params", "timestamp", "checksum", "lidar_checksum"):
            if getattr(block, name) is not None:
                f.create_dataset(name, data=getattr(block, name))
        f.flush()
        image = f.id.get_file_image()
    with open(tmp, "wb") as out:
        out.write(image)
    fsync_file(tmp)  # here, so that workers wait for their own disk writes


def commit_batch(tmp: Path, directory: Path, number: int) -> Path:
    """Commit the batch file ``tmp`` (fsynced by :func:`write_batch_file`) as
    ``batch-NNNNNN.h5`` (atomic); returns its path."""
    final = batch_path(directory, number)
    _rename(tmp, final)
    return final


@dataclass(frozen=True)
class BatchIndex:
    """What resuming needs from a committed batch, read without its images."""

    path: Path
    number: int
    sequence: str
    key: list[str]
    split: list[str]
    beams_max: int


def list_batches(directory: Path) -> list[BatchIndex]:
    """The committed batches, in commit order."""
    out = []
    for path in sorted(directory.glob(BATCH_GLOB)):
        try:
            with h5py.File(path, "r") as f:
                beams = f["beams"][()]
                attrs = read_attrs(f)
                out.append(BatchIndex(
                    path, int(path.stem.split("-")[1]), str(attrs["sequence"]), list(attrs["key"]),
                    list(attrs["split"]), int(beams.max()) if beams.size else 0,
                ))
        except (OSError, KeyError, ValueError) as exc:
            raise StoreError(f"{path}: unreadable batch of an unfinished store ({exc}); "
                             f"delete {directory} to start over") from None
    return out


def read_batch(index: BatchIndex) -> FrameBlock:
    with h5py.File(index.path, "r") as f:
        return FrameBlock(  # the images as their chunks: the store gets the same ones
            rgb=read_encoded(f["rgb"]), depth=read_encoded(f["depth"]), ranges=read_frames(f["ranges"]),
            beams=f["beams"][()],
            params=f["params"][()], timestamp=f["timestamp"][()], split=index.split,
            key=index.key, checksum=f["checksum"][()],
            lidar_depth=read_encoded(f["lidar_depth"]) if "lidar_depth" in f else None,
            lidar_ring=read_encoded(f["lidar_ring"]) if "lidar_ring" in f else None,
            lidar_checksum=f["lidar_checksum"][()] if "lidar_checksum" in f else None,
        )
