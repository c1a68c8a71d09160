"""What every msdpn command-line tool shares: one-line errors, ``--debug`` for tracebacks.

``msdpn-data`` and ``msdpn-bench`` are both :class:`MsdpnGroup` groups. A user error
(:class:`msdpn_core.MsdpnError`, a missing file) is printed as ``error: <message>`` with exit
code 1; with ``--debug`` the traceback is shown instead. Interrupting prints one line, exit 130.

A full disk, whichever command meets it and whatever library raised it
(:func:`msdpn_core.errors.disk_full_error`), is one such line too: the file being written, what
the writer keeps (the store writer and the checkpoint writer say), and the command that carries
on once there is room. That is the writer's own if it gave one, else what a command set with
:func:`set_resume_command`, else the same command line again.
"""

from __future__ import annotations

import shlex
import sys
from typing import Any

import click
from msdpn_core.errors import MsdpnError, disk_full_error

#: Errors a user can cause; everything else is a bug and keeps its traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (MsdpnError, FileNotFoundError, PermissionError)
#: ``ctx.meta`` keys: the command line as given, and the command a command says resumes it.
_COMMAND_LINE, _RESUME = "msdpn.command_line", "msdpn.resume"


def set_resume_command(ctx: click.Context, command: str) -> None:
    """Say that ``command``, not the same command line again, carries on this invocation after
    a full disk (``train`` adds ``--resume``)."""
    ctx.meta[_RESUME] = command


class MsdpnGroup(click.Group):
    """A click group that turns user errors into one line and a non-zero exit. Its ``name`` is
    the program's, as a resume command spells it."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.params.append(
            click.Option(
                ["--debug"], is_flag=True, expose_value=False, is_eager=True,
                callback=_set_debug, help="Show full tracebacks on errors.",
            )
        )

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        ctx.meta.setdefault(_COMMAND_LINE, shlex.join([self.name or ctx.info_name or "", *args]))
        return super().parse_args(ctx, args)

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except Exception as exc:
            if ctx.meta.get("msdpn.debug"):
                raise
            full = disk_full_error(exc)
            if full is not None:
                click.echo(f"error: {full.adding(resume=ctx.meta.get(_RESUME) or ctx.meta.get(_COMMAND_LINE))}",
                           err=True)
            elif isinstance(exc, USER_ERRORS):
                click.echo(error_line(exc), err=True)
            else:
                raise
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
