"""msdpn-data: the chunked store, dataset converters and training views."""

__version__ = "0.1.0"
