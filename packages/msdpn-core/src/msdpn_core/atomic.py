"""Replacing a file in one step: :func:`atomic_write`, and the fsyncs that make it durable.

A file replaced so is, after a crash, a kill or a full disk at any instant, either its previous
content or the new one, never part of it, and no temporary file is left beside it.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from msdpn_core.errors import writing


def fsync_file(path: str | Path) -> None:
    """Make ``path``'s written bytes durable."""
    with open(path, "rb+") as fh:
        os.fsync(fh.fileno())


def fsync_dir(directory: str | Path) -> None:
    """Make the renames and new names in ``directory`` durable."""
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_write(path: str | Path) -> Iterator[Path]:
    """Yield the temporary path to write ``path``'s new content to (a hidden ``.tmp`` name beside
    it); when the block ends, that file is fsynced and renamed to ``path`` in one step.

    If the block raises, the temporary file is removed and ``path`` keeps what it held; a full
    disk raises :class:`~msdpn_core.errors.DiskFullError` naming ``path``.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with writing(path):
            yield tmp
            fsync_file(tmp)
            os.replace(tmp, path)
            fsync_dir(path.parent)
    finally:
        tmp.unlink(missing_ok=True)
