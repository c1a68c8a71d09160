"""``msdpn-data``: convert datasets into the store, inspect and verify stores, synthesise data.

Each command lives beside the code it drives; this module only gathers them.
"""

from __future__ import annotations

import click

from msdpn_data.clitools import MsdpnGroup


@click.group(cls=MsdpnGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="msdpn-data")
def main() -> None:
    """Build and inspect msdpn stores: one chunked file of RGB, ground-truth depth and 2D scans."""


if __name__ == "__main__":
    main()
