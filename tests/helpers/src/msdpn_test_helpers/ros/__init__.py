"""Helpers of msdpn-ros's tests and benchmark: a real roscore on a free port, the node and a
client as real processes, and recordings with bad messages (checkpoints of untrained models:
:mod:`msdpn_bench.testing`)."""
