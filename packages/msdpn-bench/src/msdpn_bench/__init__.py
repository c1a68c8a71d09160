"""msdpn-bench: train, evaluate, profile and compare; the paper's tables and plots."""

__version__ = "0.1.0"
