"""``msdpn-bench profile``: params and MACs of registered models (Table III's columns)."""

from __future__ import annotations

import json

import click

from msdpn_bench.cli import options as opt


@click.command("profile")
@click.option("--model", "models", multiple=True, callback=opt.names, help="Model(s) to profile (default: all).")
@click.option("--size", "input_size", default="228x304", show_default=True, callback=opt.size, help="Input size HxW.")
@click.option("--input-method", type=opt.INPUT_METHOD, default=None,
              help="Input method (default: proj-d where the model takes it).")
@click.option("--arg", "args", multiple=True, metavar="KEY=VALUE",
              help="A builder argument for every model profiled, e.g. stages=4.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON records instead of a table.")
def command(models: list[str] | None, input_size: tuple[int, int], input_method: str | None,
            args: tuple[str, ...], as_json: bool) -> None:
    """Params and MACs (the paper's "FLOPs") of registered models; needs no data."""
    from msdpn_bench.profile import profile_many, profile_table

    rows = profile_many(models, input_size, input_method, opt.model_args(args))
    if as_json:
        click.echo(json.dumps([r.as_json() for r in rows], indent=2))
    else:
        click.echo(profile_table(rows), nl=False)
