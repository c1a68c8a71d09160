"""msdpn-data: the chunked store, dataset converters and training views."""

from msdpn_data.store import StoreWriter, open_store

__version__ = "0.1.0"

__all__ = ["AugmentConfig", "DepthView", "DropoutConfig", "StoreWriter", "__version__", "open_store"]

#: Exported lazily: the views import torch, which the store and the CLI do not need.
_VIEW_NAMES = ("AugmentConfig", "DepthView", "DropoutConfig")


def __getattr__(name: str) -> object:
    if name in _VIEW_NAMES:
        from msdpn_data import views

        return getattr(views, name)
    raise AttributeError(f"module 'msdpn_data' has no attribute {name!r}")
