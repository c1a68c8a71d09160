"""``msdpn-bench``: the runner behind the paper's experiments.

One module per command, each defining ``command``; the options several commands share are in
:mod:`msdpn_bench.cli.options`. Every command takes a store path or a dataset name; names
resolve under ``--data-root`` (or ``$MSDPN_DATA_ROOT``). User errors print one line and exit 1
(``--debug`` shows tracebacks). Commands import what they drive inside their bodies, so
``--help`` stays fast.
"""

from __future__ import annotations

import click
from msdpn_data.cli.group import MsdpnGroup

from msdpn_bench.cli import (
    ablation,
    compare,
    evaluate,
    export,
    plugins,
    predict,
    profile,
    reproduce,
    sweep,
    train,
)


@click.group("msdpn-bench", cls=MsdpnGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="msdpn-bench")
def main() -> None:
    """Profile, train, evaluate and compare depth models on msdpn stores."""


for _module in (profile, train, evaluate, compare, ablation, sweep, reproduce, predict, export, plugins):
    main.add_command(_module.command)
