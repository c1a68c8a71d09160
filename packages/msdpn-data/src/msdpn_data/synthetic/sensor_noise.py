"""Optional RealSense-like degradation of the ray-cast depth (``--depth-noise``).

A stereo depth camera's error grows with the square of the distance, is spatially correlated,
and the camera returns nothing beyond its range, along depth discontinuities (where one of the
two views is occluded) and in scattered blobs (low texture, reflections). This module imitates
those four effects on the exact depth; it is off by default, so the ground truth stays exact.
"""

from __future__ import annotations

import cv2
import numpy as np

#: Depth noise (1 sigma) is ``NOISE_AT_1M * z**2`` metres.
NOISE_AT_1M = 0.004
#: Farther than this, the camera reports nothing (metres).
MAX_RANGE = 10.0


def realsense_like(depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Degrade an exact depth image.

    Args:
        depth: ``(H, W)`` float32 metres, 0 = none.
        rng: the frame's noise generator.

    Returns:
        ``(H, W)`` float32 metres, quantised to 1 mm, with holes as 0.
    """
    h, w = depth.shape
    z = depth.astype(np.float32)
    coarse = cv2.resize(rng.normal(0, 1, (max(2, h // 16), max(2, w // 16))).astype(np.float32), (w, h),
                        interpolation=cv2.INTER_CUBIC)
    fine = rng.normal(0, 0.5, (h, w)).astype(np.float32)
    noisy = z + NOISE_AT_1M * z * z * (coarse + fine)
    # Holes along depth edges (relative jumps over 5 %), widened by a pixel.
    gy, gx = np.gradient(z)
    with np.errstate(divide="ignore", invalid="ignore"):
        edge = (np.hypot(gx, gy) / np.maximum(z, 1e-3)) > 0.05
    edge = cv2.dilate(edge.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    blobs = cv2.resize(rng.random((max(2, h // 8), max(2, w // 8))).astype(np.float32), (w, h),
                       interpolation=cv2.INTER_LINEAR) < 0.06
    hole = edge | blobs | (z <= 0) | (z > MAX_RANGE)
    return np.where(hole, 0.0, np.round(noisy * 1000) / 1000).astype(np.float32)
