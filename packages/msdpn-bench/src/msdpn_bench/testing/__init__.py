"""Helpers for tests of code built on msdpn-bench (plugin authors' included): checkpoints a test
can predict, export or evaluate with, without training one (docs/plugins.md).

Runtime modules never import this package.
"""

from msdpn_bench.testing.checkpoints import untrained_checkpoint

__all__ = ["untrained_checkpoint"]
