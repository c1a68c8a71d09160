"""``msdpn-data``: convert datasets into the store, inspect and verify stores, synthesise data.

Each command lives beside the code it drives; this module only gathers them.
"""

from __future__ import annotations

import click

from msdpn_data.clitools import MsdpnGroup
from msdpn_data.converters.cli import convert
from msdpn_data.overlay import overlay_command
from msdpn_data.store.commands import copy_command, info_command, verify_command
from msdpn_data.synthetic.command import synth_command


@click.group(cls=MsdpnGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="msdpn-data")
def main() -> None:
    """Build and inspect msdpn stores: one chunked file of RGB, ground-truth depth and 2D scans."""


main.add_command(convert)
main.add_command(verify_command)
main.add_command(info_command)
main.add_command(copy_command)
main.add_command(synth_command)
main.add_command(overlay_command)


if __name__ == "__main__":
    main()
