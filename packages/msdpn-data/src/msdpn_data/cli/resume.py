"""The command line a store records: what re-runs this invocation, and so resumes its store."""

from __future__ import annotations

import shlex
from typing import Any

import click
from click.core import ParameterSource

#: Parameters of the commands that change how, not what, they write: the command the store
#: records leaves them out, so that ``--workers 2`` writes the same store as ``--workers 1``.
NOT_RECORDED = ("help", "workers")


def resume_command(ctx: click.Context, **overrides: Any) -> str:
    """The shell command that re-runs this click invocation (shown to resume a store), with the
    parameters in ``overrides`` given those values instead (``None`` leaves one out).

    It names the options the user gave (and the overrides), not those left at their defaults:
    the command a user reads in a message is the one they typed, and re-running it gives the
    same defaults. The program is spelled as its root group is named (``msdpn-data``), however it
    was started (``python -m ...``).
    """
    names, c = [], ctx
    while c.parent is not None:
        names.append(c.info_name or "")
        c = c.parent
    parts = [c.command.name or "msdpn-data", *reversed(names)]
    for param in ctx.command.params:
        value = overrides[param.name] if param.name in overrides else ctx.params.get(param.name)
        if isinstance(param, click.Argument):
            parts += [str(v) for v in (value if param.nargs != 1 else [value])]
            continue
        if value is None or value == () or param.name in NOT_RECORDED:
            continue
        if param.name not in overrides and ctx.get_parameter_source(param.name) is ParameterSource.DEFAULT:
            continue
        flag = max(param.opts, key=len)
        if getattr(param, "is_flag", False):
            if value:
                parts.append(param.opts[0])
            elif param.secondary_opts:
                parts.append(param.secondary_opts[0])
            continue
        for v in value if getattr(param, "multiple", False) else [value]:
            parts += [flag, str(v)]
    return shlex.join(parts)
