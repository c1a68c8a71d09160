"""Error by image rows' distance from the laser's line: where a 2D laser gives no direct cue.

The paper argues that a 2D laser leaves the rows above and below its line without direct cues
(Sec. III-A) and that MSDPN does better there (Sec. V, Fig. 7). Each frame's **laser row** is
the median image row of its projected scan (the view's ``proj_d`` hits, weighted per hit), and a
pixel's distance from it is ``d = (row - laser row) / H`` (positive below). The bands
(:data:`BAND_NAMES`): on the line ``|d| <= 5 %``, near ``5 % < |d| <= 20 %``, far ``|d| > 20 %``,
above and below separately. A frame whose scan has no hit in the image has no laser row and
adds to no band.

Each image contributes, per band, its valid pixels, squared errors and relative errors (float64
sums, as :mod:`msdpn_bench.metrics` keeps the overall ones), so the split's banded RMSE and REL
are pooled over pixels or averaged over images just as the overall ones are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

#: The bands, top to bottom: far above, near above, the line, near below, far below.
BAND_NAMES = ("far_above", "near_above", "line", "near_below", "far_below")
#: A row is on the line within this share of the height from the laser row, near within NEAR.
LINE, NEAR = 0.05, 0.20
# Columns of a band's per-image sums.
_N, _SE, _REL = range(3)


@dataclass(frozen=True)
class BandMetrics:
    """RMSE (in the evaluation's units) and REL over one band's pixels, and what they count."""

    rmse: float
    rel: float
    pixels: int
    images: int

    def as_dict(self) -> dict[str, Any]:
        return {"rmse": self.rmse, "rel": self.rel, "pixels": self.pixels, "images": self.images}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BandMetrics:
        return cls(d["rmse"], d["rel"], d["pixels"], d["images"])


def laser_rows(proj_d: torch.Tensor) -> np.ndarray:
    """Each image's laser row: the median row of its projected scan's hits (``proj_d > 0``).

    Args:
        proj_d: ``(B, 1, H, W)`` the projected scan, metres, 0 = no hit.

    Returns:
        ``(B,)`` float64 rows (pixel centres), NaN for an image without a hit.
    """
    per_row = (proj_d.detach().to("cpu") > 0).sum(dim=(1, 3)).numpy().astype(np.float64)  # (B, H)
    total = per_row.sum(axis=1)
    cumulative = np.cumsum(per_row, axis=1)
    # the median of the hits' rows: the middle hit's row, or the mean of the two middle ones
    low = np.argmax(cumulative >= total[:, None] / 2, axis=1).astype(np.float64)
    high = np.argmax(cumulative > total[:, None] / 2, axis=1).astype(np.float64)
    return np.where(total > 0, (low + high) / 2, np.nan)


def band_of_rows(height: int, laser_row: float) -> np.ndarray:
    """``(H,)`` int64: each row's band, an index into :data:`BAND_NAMES`: the line where
    ``|d| <= LINE``, near where ``|d| <= NEAR``, far beyond, above (``d < 0``) or below; -1 for
    every row of an image without a laser row."""
    if not np.isfinite(laser_row):
        return np.full(height, -1, np.int64)
    d = (np.arange(height) - laser_row) / height
    band = np.where(np.abs(d) <= LINE, 2, np.where(np.abs(d) <= NEAR, 1, 0))  # far 0, near 1, line 2
    return np.where((d > 0) & (band < 2), 4 - band, band)  # below the line: near 3, far 4


def band_sums(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor | None,
              laser_row: np.ndarray) -> np.ndarray:
    """Per-image, per-band float64 sums: valid pixels, squared error (m^2), relative error.

    Args:
        pred: ``(B, 1, H, W)`` metres.
        gt: ``(B, 1, H, W)`` metres; 0 (or non-finite) = no ground truth.
        mask: optional ``(B, 1, H, W)`` bool; pixels outside it are ignored as well.
        laser_row: ``(B,)`` each image's laser row (:func:`laser_rows`), NaN: none.

    Returns:
        ``(B, 5, 3)`` in :data:`BAND_NAMES` order.
    """
    p = pred.detach().to("cpu", torch.float64)[:, 0].numpy()
    g = gt.detach().to("cpu", torch.float64)[:, 0].numpy()
    valid = np.isfinite(g) & (g > 0)
    if mask is not None:
        valid &= mask.detach().to("cpu", torch.bool)[:, 0].numpy()
    err = np.where(valid, p - g, 0.0)
    rel = np.abs(err) / np.where(valid, g, 1.0)
    out = np.zeros((len(p), len(BAND_NAMES), 3))
    for b in range(len(p)):
        band = band_of_rows(p.shape[1], float(laser_row[b]))
        for i in range(len(BAND_NAMES)):
            rows = band == i
            out[b, i] = valid[b, rows].sum(), (err[b, rows] ** 2).sum(), rel[b, rows].sum()
    return out


def band_metrics(sums: np.ndarray, scale: float, mode: str) -> dict[str, BandMetrics]:
    """Reduce ``(K, 5, 3)`` per-image band sums to each band's metrics: pooled over its pixels
    (``mode="pixels"``) or the mean of its images' own (``"images"``); an image counts in a band
    where it has valid pixels there. RMSE is scaled by ``scale`` (metres to the reporting unit)."""
    out = {}
    for i, name in enumerate(BAND_NAMES):
        s = sums[:, i][sums[:, i, _N] > 0]
        if not len(s):
            out[name] = BandMetrics(float("nan"), float("nan"), 0, 0)
            continue
        if mode == "pixels":
            n = s[:, _N].sum()
            rmse, rel = np.sqrt(s[:, _SE].sum() / n), s[:, _REL].sum() / n
        else:
            rmse, rel = np.sqrt(s[:, _SE] / s[:, _N]).mean(), (s[:, _REL] / s[:, _N]).mean()
        out[name] = BandMetrics(float(rmse * scale), float(rel), int(s[:, _N].sum()), len(s))
    return out
