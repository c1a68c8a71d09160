"""``msdpn-data verify PATH``: schema, counts and every frame's checksum."""

from __future__ import annotations

import sys
from pathlib import Path

import click


@click.command("verify")
@click.argument("path", type=click.Path(path_type=Path))
def command(path: Path) -> None:
    """Check PATH's schema, counts and per-frame checksums; exit 1 if anything is wrong."""
    from msdpn_data.store.verify import verify_store

    store, problems = verify_store(path)
    for p in problems:
        click.echo(f"{path}: {p}", err=True)
    if problems:
        click.echo(f"{path}: {len(problems)} problem{'s' * (len(problems) != 1)} found", err=True)
        sys.exit(1)
    click.echo(f"{path}: ok ({len(store)} frames in {len(store.sequences)} sequences, "
               f"schema {store.attrs['schema_version']}, every checksum matches)")
