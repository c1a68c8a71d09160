"""``msdpn-bench plugins``: the model plugins found, and those that failed to load."""

from __future__ import annotations

import json

import click


@click.command("plugins")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
def command(as_json: bool) -> None:
    """The installed model plugins, their versions and models, and any that failed to load."""
    from msdpn_bench.plugins import as_json as to_json
    from msdpn_bench.plugins import as_text, load_report

    report = load_report()
    if as_json:
        click.echo(json.dumps(to_json(report), indent=2))
    else:
        click.echo(as_text(report), nl=False)
