"""``python -m msdpn_bench.cli``: the ``msdpn-bench`` command."""

from msdpn_bench.cli import main

main()
