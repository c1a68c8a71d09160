"""``msdpn-data copy SRC DST``: a store into another file or backend, content unchanged."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("copy")
@click.argument("src", type=click.Path(path_type=Path))
@click.argument("dst", type=click.Path(path_type=Path))
@click.option("--backend", type=click.Choice(["hdf5", "zarr"]), default=None,
              help="Backend of DST (default: from its suffix).")
def command(src: Path, dst: Path, backend: str | None) -> None:
    """Copy the store SRC to DST (HDF5 to zarr or back); the content stays identical."""
    from msdpn_data.store.copy import copy_store

    copy_store(src, dst, backend=backend)
    click.echo(f"{dst}: copied from {src}")
