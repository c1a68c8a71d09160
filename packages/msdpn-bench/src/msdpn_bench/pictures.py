"""Depth pictures: a frame's panels side by side (the predictions' previews), rows of them (the
qualitative comparisons of the paper's Figs. 8 and 9), the scan over the image, and PNG output.

Depth is coloured with :func:`msdpn_data.colour.colourise_depth` over one range shared by every
panel of a picture (near red, far blue); pixels without a value are black. Sparse laser hits
cover a single pixel each, so they are drawn dilated to 3x3 pixels to be visible, as the paper
does. Pictures are ``(H, W, 3)`` uint8 RGB.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from msdpn_core.errors import MsdpnError
from msdpn_data.colour import colourise_depth

#: Height of the title strip above the panels of :func:`side_by_side`, pixels.
TITLE_HEIGHT = 20
#: Pixels between panels.
GAP = 4


def scan_overlay(rgb: np.ndarray, sparse: np.ndarray, vmin: float, vmax: float) -> np.ndarray:
    """The image darkened, with the projected laser hits coloured by depth and dilated to 3x3.

    Args:
        rgb: ``(H, W, 3)`` uint8.
        sparse: ``(H, W)`` metres, 0 = no hit (proj-d).
    """
    hits = (np.isfinite(sparse) & (sparse > 0)).astype(np.uint8)
    # dilate the hits and carry each hit's depth along (the largest depth under the 3x3 window)
    spread = cv2.dilate(np.where(hits > 0, sparse, 0).astype(np.float32), np.ones((3, 3), np.uint8))
    mask = cv2.dilate(hits, np.ones((3, 3), np.uint8)) > 0
    out = (rgb.astype(np.float32) * 0.45).astype(np.uint8)
    out[mask] = colourise_depth(spread[mask], vmin, vmax)  # the hits only: a stream draws one per frame
    return out


def side_by_side(panels: Sequence[np.ndarray], titles: Sequence[str]) -> np.ndarray:
    """Panels of one size next to each other, :data:`GAP` white pixels apart, each titled in a
    :data:`TITLE_HEIGHT` strip above it.

    Returns:
        ``(TITLE_HEIGHT + H, n W + (n - 1) GAP, 3)`` uint8 RGB.
    """
    if not panels or len(panels) != len(titles):
        raise MsdpnError("side_by_side needs one title per panel and at least one panel")
    h, w = panels[0].shape[:2]
    n = len(panels)
    canvas = np.full((TITLE_HEIGHT + h, n * w + (n - 1) * GAP, 3), 255, np.uint8)
    for i, (panel, title) in enumerate(zip(panels, titles, strict=True)):
        left = i * (w + GAP)
        canvas[TITLE_HEIGHT:, left:left + w] = panel
        # shrink the title until it fits its panel
        scale = 0.45
        while scale > 0.2 and cv2.getTextSize(title, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] > w - 4:
            scale -= 0.05
        cv2.putText(canvas, title, (left + 2, TITLE_HEIGHT - 6), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    (0, 0, 0), 1, cv2.LINE_AA)
    return canvas


def comparison_grid(rows: Sequence[Sequence[np.ndarray]], titles: Sequence[str], min_width: int = 160) -> np.ndarray:
    """Rows of panels (one row per frame), each row titled as :func:`side_by_side` titles it,
    :data:`GAP` white pixels apart; panels narrower than ``min_width`` are enlarged by a whole
    factor (nearest neighbour, so that single-pixel laser hits stay single pixels)."""
    if not rows:
        raise MsdpnError("comparison_grid needs at least one row")
    w = rows[0][0].shape[1]
    factor = max(1, -(-min_width // w))
    strips = [side_by_side([cv2.resize(p, None, fx=factor, fy=factor, interpolation=cv2.INTER_NEAREST)
                            for p in row], titles) for row in rows]
    gap = np.full((GAP, strips[0].shape[1], 3), 255, np.uint8)
    return np.concatenate([part for strip in strips for part in (strip, gap)][:-1])


def write_rgb_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write ``(H, W, 3)`` uint8 RGB as a PNG."""
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise MsdpnError(f"{path}: could not write the PNG")
