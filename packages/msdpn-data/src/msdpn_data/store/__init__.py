"""The msdpn store: one schema (docs/store.md) on HDF5 or zarr, written crash-safely.

``StoreWriter`` is the one writer every converter uses; ``open_store`` opens a complete store;
``copy_store`` and ``merge_stores`` write new stores from complete ones.
"""

from msdpn_data.store.copy import copy_store
from msdpn_data.store.errors import StoreError, StoreIncompleteError
from msdpn_data.store.merge import merge_stores
from msdpn_data.store.reader import Frame, FrameTable, Store, open_store
from msdpn_data.store.schema import SCHEMA_VERSION, SequenceInfo
from msdpn_data.store.writer import StoreWriter

__all__ = [
    "SCHEMA_VERSION",
    "Frame",
    "FrameTable",
    "SequenceInfo",
    "Store",
    "StoreError",
    "StoreIncompleteError",
    "StoreWriter",
    "copy_store",
    "merge_stores",
    "open_store",
]
