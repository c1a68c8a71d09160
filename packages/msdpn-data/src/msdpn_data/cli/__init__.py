"""``msdpn-data``: convert datasets into the store, inspect, verify and merge stores, synthesise data.

One module per command, each defining ``command``; options and value parsers that several
commands share are in :mod:`msdpn_data.cli.options`, the command line a store records (to
resume it) in :mod:`msdpn_data.cli.resume`; :mod:`msdpn_data.cli.group` turns user errors into
one line.
The commands import what they drive inside their bodies, so ``--help`` stays fast.
"""

from __future__ import annotations

import click

from msdpn_data.cli import convert, copy, info, merge, overlay, synth, verify
from msdpn_data.cli.group import MsdpnGroup


@click.group("msdpn-data", cls=MsdpnGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="msdpn-data")
def main() -> None:
    """Build and inspect msdpn stores: one chunked file of RGB, ground-truth depth and 2D scans."""


for _module in (convert, verify, info, copy, merge, synth, overlay):
    main.add_command(_module.command)
