"""Options and value parsers that several ``msdpn-data`` commands share."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from msdpn_data.converters.base import MIN_VALID_BEAMS, expand_items

#: ``--progress/--no-progress``: a progress bar, by default only on a terminal.
progress_option = click.option("--progress/--no-progress", default=None,
                               help="Show a progress bar (default: only on a terminal).")


def store_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The options of every command that writes a store: where, which backend, how often
    work is committed, and the progress bar."""
    for option in reversed([
        click.option("--out", "out", required=True, type=click.Path(path_type=Path),
                     help="The store to write: *.h5 (HDF5) or *.zarr."),
        click.option("--backend", type=click.Choice(["hdf5", "zarr"]), default=None,
                     help="Override the backend chosen by the --out suffix."),
        click.option("--batch-frames", type=click.IntRange(min=1), default=64, show_default=True,
                     help="Frames per committed batch: at most this much work is lost to a kill."),
        progress_option,
    ]):
        fn = option(fn)
    return fn


def conversion_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The options of every ``convert`` subcommand: parallel sequences, and the scan threshold."""
    for option in reversed([
        click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
                     help="Convert this many sequences at a time, each in a process of its own "
                          "(the store is the same for any number)."),
        click.option("--min-valid-beams", type=click.IntRange(min=0), default=MIN_VALID_BEAMS,
                     show_default=True,
                     help="Flag frames whose scan has fewer valid beams: they are kept and reported, "
                          "and training views leave them out (0 flags none)."),
    ]):
        fn = option(fn)
    return fn


def split_option(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``--split NAME=ITEMS`` (repeatable): which sequences go to which split."""
    return click.option(
        "--split", "split", multiple=True, metavar="NAME=ITEMS",
        help="Assign sequences to a split, e.g. --split train=00-08 --split test=09,10 "
             "(repeatable; items may be ranges of numbers or glob patterns). Replaces the default.",
    )(fn)


def item_list(value: str | None, option: str) -> tuple[str, ...]:
    """``"00-02,05"`` -> ``("00", "01", "02", "05")``; nothing -> ``()``."""
    return tuple(expand_items(value, option)) if value else ()


def width_by_height(_ctx: click.Context, _param: click.Parameter, value: str) -> tuple[int, int]:
    """``"304x228"`` -> ``(304, 228)``: an image size as ``WIDTHxHEIGHT``."""
    try:
        w, h = (int(x) for x in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"expected WIDTHxHEIGHT such as 304x228, got {value!r}") from None
    return w, h
