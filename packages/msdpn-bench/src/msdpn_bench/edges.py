"""Depth-boundary errors of iBims-1 (Koch et al., ECCV Workshops 2018): how close a prediction's
depth edges lie to the ground truth's (accuracy) and how many of those it finds (completeness).

Edges are Canny's (``skimage.feature.canny``, sigma sqrt(2), hysteresis thresholds 0.1 and 0.2)
on each depth map normalised to [0, 1] by its own minimum and maximum, as iBims-1's evaluation
script finds them in the prediction. iBims-1 annotates its ground-truth edges by hand; here they
are Canny's on the ground truth, over its valid pixels only (``mask``: no edge is found where
ground truth is missing, nor along the border of what is). With ``D_gt`` and ``D_pred`` the
distance (pixels) from each pixel to the nearest ground-truth and predicted edge:

- ``eps_acc`` = the mean ``D_gt`` over the predicted edges within 10 px of a ground-truth edge;
- ``eps_comp`` = the mean ``D_pred`` over the ground-truth edges;
- both 10 px (iBims-1's neighbourhood) where no predicted edge lies within it.

An image without a ground-truth edge has neither (NaN), and the split's values are the means
over the images that have them, as iBims-1 averages its images. Sparse ground truth (a projected
LiDAR) leaves Canny almost nothing after its mask, so these metrics are for dense ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

#: iBims-1's Canny settings and its neighbourhood (pixels).
SIGMA, LOW, HIGH = float(np.sqrt(2.0)), 0.1, 0.2
MAX_DISTANCE = 10.0


@dataclass(frozen=True)
class EdgeMetrics:
    """``acc`` and ``comp`` (pixels at the evaluated size) over ``images`` with ground-truth edges."""

    acc: float
    comp: float
    images: int

    def as_dict(self) -> dict[str, Any]:
        return {"eps_acc": self.acc, "eps_comp": self.comp, "units": "px", "images": self.images}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EdgeMetrics:
        return cls(d["eps_acc"], d["eps_comp"], d["images"])


def depth_edges(depth: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Canny edges of a depth map normalised to [0, 1] over ``valid`` (default: all pixels).

    Args:
        depth: ``(H, W)`` metres.
        valid: ``(H, W)`` bool, the pixels that have a depth; edges are found within it only.

    Returns:
        ``(H, W)`` bool.
    """
    from skimage.feature import canny  # scikit-image loads in about a second: only when asked

    valid = np.ones(depth.shape, bool) if valid is None else valid
    if not valid.any():
        return np.zeros(depth.shape, bool)
    low, high = depth[valid].min(), depth[valid].max()
    scaled = np.where(valid, (depth - low) / (high - low) if high > low else 0.0, 0.0)
    return canny(scaled, sigma=SIGMA, low_threshold=LOW, high_threshold=HIGH, mask=valid)


def boundary_errors(pred_edges: np.ndarray, gt_edges: np.ndarray) -> tuple[float, float]:
    """``(eps_acc, eps_comp)`` of one image's edge maps (``(H, W)`` bool each), pixels."""
    from scipy.ndimage import distance_transform_edt

    if not gt_edges.any():
        return float("nan"), float("nan")
    d_gt = distance_transform_edt(~gt_edges)
    near = pred_edges & (d_gt < MAX_DISTANCE)
    if not near.any():
        return MAX_DISTANCE, MAX_DISTANCE
    d_pred = distance_transform_edt(~pred_edges)
    return float(d_gt[near].mean()), float(d_pred[gt_edges].mean())


def edge_errors(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor | None = None) -> np.ndarray:
    """Per-image ``(eps_acc, eps_comp)``.

    Args:
        pred: ``(B, 1, H, W)`` metres.
        gt: ``(B, 1, H, W)`` metres; 0 (or non-finite) = no ground truth.
        mask: optional ``(B, 1, H, W)`` bool; ground truth outside it counts as missing.

    Returns:
        ``(B, 2)`` float64 pixels, NaN for an image without a ground-truth edge.
    """
    p = pred.detach().to("cpu", torch.float64)[:, 0].numpy()
    g = gt.detach().to("cpu", torch.float64)[:, 0].numpy()
    valid = np.isfinite(g) & (g > 0)
    if mask is not None:
        valid &= mask.detach().to("cpu", torch.bool)[:, 0].numpy()
    return np.array([boundary_errors(depth_edges(p[b]), depth_edges(g[b], valid[b])) for b in range(len(p))],
                    np.float64).reshape(-1, 2)


def edge_metrics(errors: np.ndarray) -> EdgeMetrics:
    """The means of ``(K, 2)`` per-image errors over the images that have them."""
    have = np.isfinite(errors[:, 0])
    if not have.any():
        return EdgeMetrics(float("nan"), float("nan"), 0)
    return EdgeMetrics(float(errors[have, 0].mean()), float(errors[have, 1].mean()), int(have.sum()))
