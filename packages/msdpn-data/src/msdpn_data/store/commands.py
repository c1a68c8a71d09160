"""The store's ``msdpn-data`` commands: ``verify``, ``info`` and ``copy``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from msdpn_data.store.copy import copy_store
from msdpn_data.store.info import format_info, store_info
from msdpn_data.store.verify import verify_store


@click.command("verify")
@click.argument("path", type=click.Path(path_type=Path))
def verify_command(path: Path) -> None:
    """Check PATH's schema, counts and per-frame checksums; exit 1 if anything is wrong."""
    store, problems = verify_store(path)
    for p in problems:
        click.echo(f"{path}: {p}", err=True)
    if problems:
        click.echo(f"{path}: {len(problems)} problem{'s' * (len(problems) != 1)} found", err=True)
        sys.exit(1)
    click.echo(f"{path}: ok ({len(store)} frames in {len(store.sequences)} sequences, "
               f"schema {store.attrs['schema_version']}, every checksum matches)")


@click.command("info")
@click.argument("path", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print machine-readable JSON.")
def info_command(path: Path, as_json: bool) -> None:
    """Summarise PATH: frames per split and sequence, size, sensor geometry, scan rows."""
    info = store_info(path)
    click.echo(json.dumps(info, indent=2) if as_json else format_info(info))


@click.command("copy")
@click.argument("src", type=click.Path(path_type=Path))
@click.argument("dst", type=click.Path(path_type=Path))
@click.option("--backend", type=click.Choice(["hdf5", "zarr"]), default=None,
              help="Backend of DST (default: from its suffix).")
def copy_command(src: Path, dst: Path, backend: str | None) -> None:
    """Copy the store SRC to DST (HDF5 to zarr or back); the content stays identical."""
    copy_store(src, dst, backend=backend)
    click.echo(f"{dst}: copied from {src}")
