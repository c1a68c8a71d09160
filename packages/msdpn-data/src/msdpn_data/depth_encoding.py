"""Depth as integer millimetres: how the store keeps ground truth, and how 16-bit depth PNGs hold it;
and KITTI depth completion's 16-bit PNGs, whose unit is 1/256 m.

Here, below the store, so that what only decodes depth (the renderer, the file readers) loads
neither the store nor h5py. The writer's side, which refuses depth it cannot hold, is
:func:`msdpn_data.store.schema.encode_depth`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Largest depth uint16 millimetres can hold; deeper ranges use uint32 millimetres.
UINT16_MAX_M = 65.535
#: KITTI depth completion's PNGs (``data_depth_annotated``, ``data_depth_velodyne``,
#: ``depth_selection``): uint16, depth = value / 256 metres, 0 = none (its devkit's readme).
KITTI_DEPTH_SCALE = 256.0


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


def encode_kitti_depth(depth: np.ndarray) -> np.ndarray:
    """``(H, W)`` metres -> KITTI's uint16 ``round(depth * 256)`` (0, NaN and inf: 0; clipped to
    65535, 255.996 m)."""
    d = np.nan_to_num(np.asarray(depth, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(np.rint(d * KITTI_DEPTH_SCALE), 0, np.iinfo(np.uint16).max).astype(np.uint16)


def decode_kitti_depth(raw: np.ndarray) -> np.ndarray:
    """KITTI's uint16 -> ``(H, W)`` float32 metres, ``value / 256``; 0 stays 0."""
    return np.divide(raw, np.float32(KITTI_DEPTH_SCALE), dtype=np.float32)
