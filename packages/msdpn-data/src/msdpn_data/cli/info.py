"""``msdpn-data info PATH [--json]``: what a store holds."""

from __future__ import annotations

import json
from pathlib import Path

import click


@click.command("info")
@click.argument("path", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print machine-readable JSON.")
def command(path: Path, as_json: bool) -> None:
    """Summarise PATH: frames per split and sequence, size, sensor geometry, scan rows."""
    from msdpn_data.store.info import format_info, store_info

    info = store_info(path)
    click.echo(json.dumps(info, indent=2) if as_json else format_info(info))
