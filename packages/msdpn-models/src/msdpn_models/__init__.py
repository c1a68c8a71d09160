"""msdpn-models: MSDPN and its baselines behind a pluggy model registry."""

__version__ = "0.1.0"
