"""``msdpn-data copy SRC DST``: a store into another file, backend or frame codec, content unchanged."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("copy")
@click.argument("src", type=click.Path(path_type=Path))
@click.argument("dst", type=click.Path(path_type=Path))
@click.option("--backend", type=click.Choice(["hdf5", "zarr"]), default=None,
              help="Backend of DST (default: from its suffix).")
@click.option("--codec", type=click.Choice(["blosc", "gzip"]), default="blosc", show_default=True,
              help="Compression of DST's frames: blosc (Blosc/LZ4, fast to read; other HDF5 tools need "
                   "hdf5plugin) or gzip (deflate, built into every HDF5 reader: HDFView, MATLAB, plain h5py).")
def command(src: Path, dst: Path, backend: str | None, codec: str) -> None:
    """Copy the store SRC to DST (HDF5 to zarr or back, or to another codec); the content stays identical."""
    from msdpn_data.store.copy import copy_store

    copy_store(src, dst, backend=backend, codec=codec)
    click.echo(f"{dst}: copied from {src}" + (f" ({codec} frames)" if codec != "blosc" else ""))
