"""The KITTI depth completion benchmark's metrics, as its devkit computes them (``evaluate_depth.cpp``).

Over each image's pixels with ground truth, the devkit takes the mean absolute error (MAE), the
root mean squared error (RMSE) and the same two of the inverse depth (iMAE, iRMSE: of
``1/gt - 1/pred``); then every metric is the **mean over images**, whatever the pooling of our own
metrics (``eval.mode``). The leaderboard reports depth errors in millimetres and inverse ones in
1/km, and so do these (metres x 1000, 1/m x 1000).

The devkit reads predictions from 16-bit PNGs (1/256 m) and fills a pixel without a value from
its neighbours; a prediction here is a dense float map, and a value at or below 1 mm counts as
1 mm, so that its inverse is finite. At a view size below the benchmark's 352x1216 the ground truth
is the nearest neighbour of the stored one (docs/concepts/metrics.md), so the numbers match the
devkit's only at the full size.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

#: The smallest prediction taken as it is, metres: a smaller one (or 0) counts as this.
MIN_PREDICTION = 1e-3
# Columns of an image's sums.
_N, _AE, _SE, _IAE, _ISE = range(5)


@dataclass(frozen=True)
class KittiDcMetrics:
    """The benchmark's four metrics over ``images`` (the mean of each image's).

    Attributes:
        rmse, mae: millimetres.
        irmse, imae: 1/km.
        images: images with ground truth.
    """

    rmse: float
    mae: float
    irmse: float
    imae: float
    images: int

    def as_dict(self) -> dict[str, Any]:
        return {"rmse": self.rmse, "mae": self.mae, "irmse": self.irmse, "imae": self.imae,
                "units": {"rmse": "mm", "mae": "mm", "irmse": "1/km", "imae": "1/km"}, "images": self.images}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> KittiDcMetrics:
        return cls(d["rmse"], d["mae"], d["irmse"], d["imae"], d["images"])

    @classmethod
    def mean_of(cls, per_seed: list[KittiDcMetrics]) -> KittiDcMetrics:
        """The seeds' mean of each metric."""
        return cls(*(float(np.mean([getattr(m, key) for m in per_seed])) for key in ("rmse", "mae", "irmse", "imae")),
                   per_seed[0].images)


def kitti_dc_sums(p: torch.Tensor, g: torch.Tensor, valid: torch.Tensor, g_safe: torch.Tensor) -> np.ndarray:
    """Per-image float64 sums over the pixels with ground truth.

    The four arguments are :func:`msdpn_bench.metrics.scored_pixels` of a ``(B, 1, H, W)``
    prediction and its ground truth.

    Args:
        p: ``(B, H*W)`` float64 predicted depth, metres.
        g: ``(B, H*W)`` float64 ground truth, metres.
        valid: ``(B, H*W)`` bool, the pixels with ground truth.
        g_safe: ``g`` with 1 where there is none.

    Returns:
        ``(B, 5)``: pixels, sum of ``|e|`` (m), of ``e^2`` (m^2), of ``|1/gt - 1/pred|`` (1/m)
        and of its square.
    """
    p = p.clamp_min(MIN_PREDICTION)
    err = torch.where(valid, p - g_safe, torch.zeros_like(g))
    inv = torch.where(valid, 1.0 / g_safe - 1.0 / p, torch.zeros_like(g))
    sums = [valid.sum(1, dtype=torch.float64), err.abs().sum(1), (err * err).sum(1), inv.abs().sum(1),
            (inv * inv).sum(1)]
    return torch.stack(sums, dim=1).numpy()


def kitti_dc_metrics(sums: np.ndarray) -> KittiDcMetrics:
    """The benchmark's metrics from ``(K, 5)`` :func:`kitti_dc_sums`: each image's, then their
    mean over the images that have ground truth (NaN with none)."""
    sums = np.asarray(sums, np.float64).reshape(-1, 5)
    sums = sums[sums[:, _N] > 0]
    if not len(sums):
        nan = float("nan")
        return KittiDcMetrics(nan, nan, nan, nan, 0)
    n = sums[:, _N]
    per_image = (np.sqrt(sums[:, _SE] / n), sums[:, _AE] / n, np.sqrt(sums[:, _ISE] / n), sums[:, _IAE] / n)
    rmse, mae, irmse, imae = (1000.0 * float(v.mean()) for v in per_image)
    return KittiDcMetrics(rmse, mae, irmse, imae, len(sums))
