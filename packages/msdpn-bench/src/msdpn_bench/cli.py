"""``msdpn-bench``: the runner behind the paper's experiments."""

from __future__ import annotations

import click

from msdpn_data.clitools import MsdpnGroup


@click.group(cls=MsdpnGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="msdpn-bench")
def main() -> None:
    """Profile, train, evaluate and compare depth models on msdpn stores."""


if __name__ == "__main__":
    main()
