"""Time matching: which reference measurement (a scan, a depth image) goes with each image."""

from __future__ import annotations

import numpy as np


def match_nearest(query: np.ndarray, reference: np.ndarray, tolerance: float) -> np.ndarray:
    """For each query time, the index of the nearest reference time within ``tolerance``.

    Args:
        query: ``(N,)`` times, seconds.
        reference: ``(M,)`` times, seconds, any order.
        tolerance: largest accepted ``|query - reference|``, seconds (inclusive).

    Returns:
        ``(N,)`` int64 indices into ``reference``; ``-1`` where nothing is within tolerance.
    """
    q = np.asarray(query, dtype=np.float64).reshape(-1)
    r = np.asarray(reference, dtype=np.float64).reshape(-1)
    out = np.full(q.size, -1, dtype=np.int64)
    if r.size == 0 or q.size == 0:
        return out
    order = np.argsort(r, kind="stable")
    rs = r[order]
    right = np.clip(np.searchsorted(rs, q), 0, rs.size - 1)
    left = np.clip(right - 1, 0, rs.size - 1)
    pick = np.where(np.abs(rs[left] - q) <= np.abs(rs[right] - q), left, right)
    ok = np.abs(rs[pick] - q) <= tolerance + 1e-12
    out[ok] = order[pick[ok]]
    return out
