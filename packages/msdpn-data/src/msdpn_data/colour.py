"""Depth as colour: the one colour scale of every depth picture msdpn draws.

Near is red and far is blue (the jet map, reversed), as the paper draws its scans (Fig. 2b);
pixels without a value are black. The scan overlay, the prediction previews and the
qualitative comparisons all colour depth with :func:`colourise_depth`, so their colours agree.
"""

from __future__ import annotations

import cv2
import numpy as np

# jet's 256 colours as RGB, reversed: index 0 (vmin, near) is red, index 255 (vmax, far) blue
_LUT = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_JET)[::-1, 0, ::-1].copy()


def depth_range(*depths: np.ndarray | None) -> tuple[float, float]:
    """``(vmin, vmax)`` metres over the valid (finite, > 0) values of the first depth array that
    has any; ``(0, 1)`` when none has."""
    for d in depths:
        if d is None:
            continue
        valid = d[np.isfinite(d) & (d > 0)]
        if valid.size:
            lo, hi = float(valid.min()), float(valid.max())
            return lo, hi if hi > lo else lo + 1e-3
    return 0.0, 1.0


def colourise_depth(depth: np.ndarray, vmin: float, vmax: float) -> np.ndarray:
    """Depth in metres, any shape ``S`` -> ``S + (3,)`` uint8 RGB on the scale ``[vmin, vmax]``.

    ``vmin`` is red, ``vmax`` blue; values outside are clipped; no value (``<= 0``, NaN) is black.
    """
    d = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)
    t = np.clip((np.nan_to_num(d) - vmin) / max(vmax - vmin, 1e-6), 0.0, 1.0)
    rgb = _LUT[np.rint(t * 255).astype(np.int64)]
    rgb[~valid] = 0
    return rgb
