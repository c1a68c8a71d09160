"""Options and value parsers that several ``msdpn-data`` commands share."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import click

#: ``--min-valid-beams``' default: frames whose scans have fewer valid beams are kept but
#: flagged, and training views leave them out (docs/store.md says why 100).
MIN_VALID_BEAMS = 100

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
    """The options of every ``convert`` subcommand: the store's (:func:`store_options`), parallel
    sequences, and the scan threshold."""
    for option in reversed([
        click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
                     callback=_start_workers,
                     help="Convert this many sequences at a time, each in a process of its own "
                          "(the store is the same for any number)."),
        click.option("--min-valid-beams", type=click.IntRange(min=0), default=MIN_VALID_BEAMS,
                     show_default=True,
                     help="Flag frames whose scan has fewer valid beams: they are kept and reported, "
                          "and training views leave them out (0 flags none)."),
    ]):
        fn = option(fn)
    return store_options(fn)


def _start_workers(ctx: click.Context, _param: click.Parameter, value: int) -> int:
    """``--workers N > 1``: start the workers' fork server while the sources are read."""
    if value > 1 and not ctx.resilient_parsing:
        from msdpn_data.converters.workers import start_early

        # the subcommand names its converter (kitti-dc: kitti_dc)
        start_early(f"msdpn_data.converters.{ctx.info_name.replace('-', '_')}")
    return value


def slice_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """How a 2D scan is cut from a Velodyne (``SliceConfig``): its plane, height and layout."""
    for option in reversed([
        click.option("--slice-elevation", type=float, default=0.0, show_default=True,
                     help="Elevation (deg) of the 2D slice plane: the Velodyne ring nearest it becomes the scan."),
        click.option("--slice-height", type=float, default=None, metavar="M",
                     help="Height (m) the rings' elevations are seen from and the laser frame is raised to; "
                          "default: each laser's own firing height, estimated."),
        click.option("--scan-resolution", type=click.FloatRange(min=0.01, max=10.0), default=0.25,
                     show_default=True, help="Angular resolution (deg) of the simulated 2D scan."),
        click.option("--scan-fov", type=click.FloatRange(min=1.0, max=360.0), default=360.0, show_default=True,
                     help="Field of view (deg) of the simulated 2D scan, centred straight ahead."),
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


def parse_groups(spec: Sequence[str], option: str) -> dict[str, str]:
    """Parse ``NAME=ITEM,ITEM-ITEM`` specs into ``{item: NAME}``; ranges of digits expand.

    ``("train=00-02,05", "test=03")`` gives ``{"00": "train", "01": "train", ..., "03": "test"}``.
    Items keep the zero padding of the range's first bound. A pattern item (with ``*``) is kept
    as is, to be matched with :func:`fnmatch.fnmatch`.
    """
    out: dict[str, str] = {}
    for entry in spec:
        name, sep, items = entry.partition("=")
        if not sep or not name or not items:
            raise click.BadParameter(f"expected NAME=ITEMS, got {entry!r}", param_hint=option)
        for item in expand_items(items, option):
            out[item] = name
    return out


def expand_items(items: str, option: str) -> list[str]:
    """``"00-02,05"`` -> ``["00", "01", "02", "05"]``; non-numeric items are kept verbatim."""
    out: list[str] = []
    for part in filter(None, (p.strip() for p in items.split(","))):
        lo, dash, hi = part.partition("-")
        if dash and lo.isdigit() and hi.isdigit():
            if int(hi) < int(lo):
                raise click.BadParameter(f"empty range {part!r}", param_hint=option)
            out += [f"{i:0{len(lo)}d}" for i in range(int(lo), int(hi) + 1)]
        else:
            out.append(part)
    return out


def height_by_width(_ctx: click.Context, _param: click.Parameter, value: str | None) -> tuple[int, int] | None:
    """``"228x304"`` -> ``(228, 304)``: an image size as ``HxW``, height first, as ``data.size``,
    array shapes and torch have it (the paper writes W x H: its 304x228 is 228x304 here)."""
    if value is None:
        return None
    h, sep, w = value.lower().partition("x")
    if not sep or not h.isdigit() or not w.isdigit() or int(h) < 1 or int(w) < 1:
        raise click.BadParameter(f"{value!r}: expected HxW in pixels, height first, e.g. 228x304")
    return int(h), int(w)


def topic_options(prefix: str = "", default: str | None = "the bag's only one") -> Callable[[Any], Any]:
    """``--image-topic``, ``--scan-topic`` and ``--camera-info-topic``: the topics of a recording
    (``msdpn-data convert rosbag``, ``msdpn-bench predict --bag``) or of a live rig
    (``msdpn-ros``), each ``None`` when not given; found as image_transport names them
    (:mod:`msdpn_data.ros.topics`).

    Args:
        prefix: put before each help text (``"With --bag: "``).
        default: what an unset image or scan topic becomes, for the help; ``None``: they are
            required (a live rig's master may list many).
    """
    said = f" (default: {default})." if default else " (required)."
    the = f"{prefix}the" if prefix else "The"
    options = [
        click.option("--image-topic", default=None,
                     help=f"{the} colour Image or CompressedImage topic; X finds X/compressed where only that is "
                          f"there, as image_transport names it{said}"),
        click.option("--scan-topic", default=None, help=f"{the} LaserScan topic{said}"),
        click.option("--camera-info-topic", default=None,
                     help=f"{the} CameraInfo topic (default: camera_info beside the image's base topic, X/camera_info "
                          f"for X/image_raw/compressed too, as image_transport publishes it)."),
    ]

    def decorate(f: Any) -> Any:
        for option in reversed(options):
            f = option(f)
        return f
    return decorate
