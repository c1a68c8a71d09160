"""Depth as integer millimetres: how the store keeps ground truth, and how 16-bit depth PNGs hold it.

Here, below the store, so that what only decodes depth (the renderer, the file readers) loads
neither the store nor h5py. The writer's side, which refuses depth it cannot hold, is
:func:`msdpn_data.store.schema.encode_depth`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Largest depth uint16 millimetres can hold; deeper ranges use uint32 millimetres.
UINT16_MAX_M = 65.535


def depth_encoding(depth_range: tuple[float, float]) -> dict[str, Any]:
    """The depth encoding for a store whose valid ground truth is ``depth_range`` metres.

    Depth is stored as integer millimetres, ``round(depth_m * 1000)``, 0 = no ground truth:
    uint16 when ``depth_range[1] <= 65.535`` m, else uint32 (up to 4294 km).
    """
    dtype = "uint16" if depth_range[1] <= UINT16_MAX_M else "uint32"
    return {"dtype": dtype, "unit": "mm", "scale_m": 0.001, "none": 0}


def decode_depth(mm: np.ndarray) -> np.ndarray:
    """Integer millimetres -> ``(H, W)`` float32 metres, ``float32(mm) / 1000``; 0 stays 0."""
    return np.divide(mm, np.float32(1000.0), dtype=np.float32)  # one pass, no temporary
