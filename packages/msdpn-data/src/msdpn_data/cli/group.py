"""What every msdpn command-line tool shares: one-line errors, ``--debug`` for tracebacks.

``msdpn-data`` and ``msdpn-bench`` are both :class:`MsdpnGroup` groups. A user error
(:class:`msdpn_core.MsdpnError`, a missing file) is printed as ``error: <message>`` with exit
code 1; with ``--debug`` the traceback is shown instead. Interrupting prints one line, exit 130.
"""

from __future__ import annotations

import sys
from typing import Any

import click
from msdpn_core.errors import MsdpnError

#: Errors a user can cause; everything else is a bug and keeps its traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (MsdpnError, FileNotFoundError, PermissionError)


class MsdpnGroup(click.Group):
    """A click group that turns user errors into one line and a non-zero exit."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.params.append(
            click.Option(
                ["--debug"], is_flag=True, expose_value=False, is_eager=True,
                callback=_set_debug, help="Show full tracebacks on errors.",
            )
        )

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except USER_ERRORS as exc:
            if ctx.meta.get("msdpn.debug"):
                raise
            click.echo(error_line(exc), err=True)
            sys.exit(1)
        except KeyboardInterrupt:
            if ctx.meta.get("msdpn.debug"):
                raise
            click.echo("interrupted: re-run the same command to resume", err=True)
            sys.exit(130)


def error_line(exc: BaseException) -> str:
    """``error: <message>``: how every msdpn command prints a user error (one of :data:`USER_ERRORS`).

    Args:
        exc: the error; an ``OSError`` is said as ``FILE: problem``.
    """
    message = str(exc) or type(exc).__name__
    if isinstance(exc, OSError) and exc.filename is not None:
        message = f"{exc.filename}: {exc.strerror or exc}"
    return f"error: {message}"


def _set_debug(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
    if value:
        ctx.meta["msdpn.debug"] = True
