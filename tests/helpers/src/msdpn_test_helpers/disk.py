"""A folder whose disk fills up, for the tests of what every writer does then.

:class:`SmallDisk` mounts a small tmpfs on the folder where this process may (root, as in CI),
and otherwise limits the size of every file that the commands it runs may write
(``RLIMIT_FSIZE``, so that a write past it fails with ``EFBIG``). Either way :meth:`SmallDisk.fill`
leaves a given room, :meth:`SmallDisk.free` gives the room back, and :meth:`SmallDisk.run` runs a
command under those conditions. The ``small_disk`` fixture yields one and unmounts it after.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

#: The tmpfs's size: room for a few small stores and checkpoints, written twice.
CAPACITY = 96 << 20


class SmallDisk:
    """The folder ``path``, on a ``capacity``-byte tmpfs if one can be mounted, else on the
    machine's disk with a file-size limit on the commands :meth:`run` starts.

    Attributes:
        path: the folder.
        tmpfs: whether it is a tmpfs (else ``RLIMIT_FSIZE`` stands in for a full disk).
    """

    def __init__(self, path: Path, capacity: int = CAPACITY) -> None:
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self._limit: int | None = None
        self._filler = self.path / ".filler"
        try:
            done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={capacity}", "tmpfs", str(self.path)],
                                  capture_output=True, timeout=30)
            self.tmpfs = done.returncode == 0
        except OSError:  # no mount command
            self.tmpfs = False

    def fill(self, room: int) -> None:
        """Leave ``room`` bytes: a filler file takes the rest of the tmpfs; or, without one,
        no file a command writes may grow past ``room`` bytes."""
        if not self.tmpfs:
            self._limit = room
            return
        self._filler.unlink(missing_ok=True)
        st = os.statvfs(self.path)
        free = st.f_bavail * st.f_frsize
        fd = os.open(self._filler, os.O_CREAT | os.O_WRONLY, 0o600)
        try:
            os.posix_fallocate(fd, 0, max(1, free - room))
        finally:
            os.close(fd)

    def free(self) -> None:
        """Give the room back: the filler deleted, or no file-size limit."""
        self._filler.unlink(missing_ok=True)
        self._limit = None

    def run(self, args: Sequence[str], **kwargs: object) -> subprocess.CompletedProcess[str]:
        """``subprocess.run(args)`` with text output captured, under the file-size limit if one
        is set (its ``SIGXFSZ`` ignored, so that the write fails with ``EFBIG`` instead)."""
        limit = self._limit

        def limited() -> None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

        return subprocess.run(list(args), capture_output=True, text=True, timeout=600,
                              preexec_fn=limited if limit is not None else None, **kwargs)  # type: ignore[call-overload]

    def close(self) -> None:
        """Unmount the tmpfs (lazily, should anything still hold it)."""
        if self.tmpfs:
            subprocess.run(["umount", "-l", str(self.path)], capture_output=True, timeout=30)
            self.tmpfs = False


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[SmallDisk]:
    """A :class:`SmallDisk` at ``tmp_path / "disk"``, unmounted after the test."""
    disk = SmallDisk(tmp_path / "disk")
    try:
        yield disk
    finally:
        disk.close()
