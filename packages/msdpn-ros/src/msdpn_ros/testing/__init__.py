"""Helpers of msdpn-ros's tests and benchmark: a real roscore on a free port, the node and a
client as real processes, and checkpoints of untrained models. Imported by tests only."""
