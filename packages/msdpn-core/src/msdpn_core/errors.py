"""Error types shared by every msdpn package.

Every error a user can cause by handing us bad input derives from :class:`MsdpnError`, so a
command-line front end can print it as one line and exit non-zero, without a traceback.

A full disk is one of them: :func:`writing` turns whatever a library raises when a write finds
no room (an ``OSError`` with ``ENOSPC``, ``EDQUOT`` or ``EFBIG``, h5py's, safetensors') into a
:class:`DiskFullError` naming the file, and the writers that know more (the store writer: what
the store holds so far and the command that resumes it) add it with :meth:`DiskFullError.adding`.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


class MsdpnError(Exception):
    """Base class of the errors caused by bad input (files, options, data)."""


class GeometryError(MsdpnError, ValueError):
    """An invalid geometric quantity: a non-rigid rotation, a bad intrinsic matrix, a bad scan."""


class CalibrationError(MsdpnError, ValueError):
    """A calibration file is missing, malformed, incomplete or inconsistent.

    The message always names the file, the key or line, and what was expected.
    """

    def __init__(self, path: object, problem: str, *, key: str | None = None) -> None:
        where = f"{path}" + (f" [{key}]" if key else "")
        super().__init__(f"{where}: {problem}")
        self.path = path
        self.key = key
        self.problem = problem


def one_line(exc: BaseException, *, with_type: bool = False) -> str:
    """The first line of ``exc``'s message, fit to quote in a one-line error.

    An exception without a message gives its type's name. ``with_type=True`` prefixes the type,
    ``"ValueError: first line"``, for reports that list failures of foreign code.
    """
    lines = str(exc).strip().splitlines()
    if not lines:
        return type(exc).__name__
    return f"{type(exc).__name__}: {lines[0]}" if with_type else lines[0]


#: Why a write found no room, by ``errno``: the disk, a quota, or the largest file allowed.
DISK_FULL_REASONS = {
    errno.ENOSPC: "no space left on the device",
    errno.EDQUOT: "the disk quota is used up",
    errno.EFBIG: "the file reached the largest size allowed (the file system's, or ulimit -f)",
}


class DiskFullError(MsdpnError):
    """A write found no room: the device is full, a quota is used up, or a file-size limit hit.

    Its message is one line: the file being written, why, what is kept so far (``held``), and the
    command that carries on once there is room (``resume``).

    Attributes:
        path: the file (or store) being written; ``None`` when nobody said.
        errno: ``ENOSPC``, ``EDQUOT`` or ``EFBIG``.
        held: what is kept so far, for the message (``"the store holds 96 frames so far ..."``).
        resume: the command that carries on.
    """

    def __init__(self, path: object, code: int, *, held: str | None = None, resume: str | None = None) -> None:
        super().__init__(path, code)
        self.path, self.errno, self.held, self.resume = path, code, held, resume

    def __str__(self) -> str:
        reason = DISK_FULL_REASONS.get(self.errno, os.strerror(self.errno))
        parts = [f"{self.path}: {reason}" if self.path is not None else f"a write failed: {reason}"]
        if self.held:
            parts.append(self.held)
        parts.append(f"free space, then resume with: {self.resume}" if self.resume
                     else "free space, then run the same command again")
        return "; ".join(parts)

    def adding(self, *, held: str | None = None, resume: str | None = None) -> DiskFullError:
        """This error with ``held`` and ``resume`` where it has none yet: the writer nearest the
        write says it first."""
        return DiskFullError(self.path, self.errno, held=self.held or held, resume=self.resume or resume)

    def __reduce__(self) -> tuple[Any, ...]:  # pickled by conversion workers: keep every field
        return type(self), (self.path, self.errno), {"held": self.held, "resume": self.resume}


def disk_full_errno(exc: BaseException | None) -> int | None:
    """The ``errno`` of a write that found no room (:data:`DISK_FULL_REASONS`), if ``exc`` or an
    exception it was raised from is one; else ``None``.

    ``OSError`` s carry it as ``errno``; other libraries only in their message (HDF5 writes
    ``errno = 28``, Rust's I/O errors ``(os error 28)``), which is read too.
    """
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, DiskFullError):
            return exc.errno
        if isinstance(exc, OSError) and exc.errno in DISK_FULL_REASONS:
            return exc.errno
        text = str(exc)
        for code in DISK_FULL_REASONS:
            if f"errno = {code}," in text or f"(os error {code})" in text or os.strerror(code) in text:
                return code
        exc = exc.__cause__ or exc.__context__
    return None


def disk_full_error(exc: BaseException) -> DiskFullError | None:
    """``exc`` as a :class:`DiskFullError` (naming ``exc.filename`` where an ``OSError`` has
    one), or ``None`` if it is not a full disk."""
    if isinstance(exc, DiskFullError):
        return exc
    code = disk_full_errno(exc)
    if code is None:
        return None
    return DiskFullError(exc.filename if isinstance(exc, OSError) else None, code)


@contextmanager
def writing(path: object) -> Iterator[None]:
    """Raise a :class:`DiskFullError` naming ``path`` (the file being written) for a full disk
    met in the block, from the library's own error; other errors pass unchanged."""
    try:
        yield
    except DiskFullError:
        raise
    except Exception as exc:
        code = disk_full_errno(exc)
        if code is None:
            raise
        raise DiskFullError(path, code) from exc
