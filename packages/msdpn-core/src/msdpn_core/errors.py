"""Error types shared by every msdpn package.

Every error a user can cause by handing us bad input derives from :class:`MsdpnError`, so a
command-line front end can print it as one line and exit non-zero, without a traceback.
"""

from __future__ import annotations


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
