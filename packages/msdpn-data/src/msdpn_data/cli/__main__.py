"""``python -m msdpn_data.cli``: the ``msdpn-data`` command."""

from msdpn_data.cli import main

main()
