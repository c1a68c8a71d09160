"""``msdpn-data merge A B ... --out ALL``: stores converted separately joined into one."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("merge")
@click.argument("parts", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", required=True, type=click.Path(path_type=Path),
              help="The store to write: *.h5 (HDF5) or *.zarr.")
@click.option("--backend", type=click.Choice(["hdf5", "zarr"]), default=None,
              help="Backend of OUT (default: from its suffix).")
@click.pass_context
def command(ctx: click.Context, parts: tuple[Path, ...], out: Path, backend: str | None) -> None:
    """Join stores of one dataset converted separately (a sequence per machine, say) into OUT.

    OUT holds the stores' sequences in the order given, and equals one conversion of them all
    (docs/store.md says what differs: the command and options it records).
    """
    from msdpn_data.cli.resume import resume_command
    from msdpn_data.store import merge_stores, open_store

    merge_stores(parts, out, command=resume_command(ctx), backend=backend)
    with open_store(out) as store:
        click.echo(f"{out}: {len(store)} frames in {len(store.sequences)} sequences, "
                   f"merged from {len(parts)} stores")
