"""msdpn-data: the chunked store, dataset converters and training views."""

__version__ = "0.1.0"

__all__ = ["AugmentConfig", "DepthView", "DropoutConfig", "StoreWriter", "__version__", "open_store"]

#: Exported lazily: the store loads h5py and the views torch, and what needs neither (the
#: renderer, a converter's sources, the command line's ``--help``) must not load them.
_STORE_NAMES = ("StoreWriter", "open_store")
_VIEW_NAMES = ("AugmentConfig", "DepthView", "DropoutConfig")


def __getattr__(name: str) -> object:
    if name in _STORE_NAMES:
        from msdpn_data import store

        return getattr(store, name)
    if name in _VIEW_NAMES:
        from msdpn_data import views

        return getattr(views, name)
    raise AttributeError(f"module 'msdpn_data' has no attribute {name!r}")
