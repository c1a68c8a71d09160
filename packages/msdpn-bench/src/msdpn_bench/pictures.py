"""Depth pictures: a frame's panels side by side (the predictions' previews), rows of them (the
qualitative comparisons of the paper's Figs. 8 and 9), the scan over the image, the error, colour
bars, and PNG output.

Depth is coloured with :func:`msdpn_data.colour.colourise_depth` (turbo by default: near = dark
blue, far = dark red) over one range shared by every panel of a row, and errors
(``|prediction - ground truth|``) with viridis (small = dark purple, large = yellow) from 0;
each row ends with a colour bar of each scale, in metres, titled with what it colours and the
map's name. Pixels without a value are black. Sparse laser hits cover a single pixel each, so
they are drawn dilated to 3x3 pixels to be visible, as the paper does. Pictures are
``(H, W, 3)`` uint8 RGB.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from msdpn_core.errors import MsdpnError
from msdpn_data.colour import DEPTH_MAP, ERROR_MAP, colour_lut, colourise, colourise_depth

#: Height of the title strip above the panels of :func:`side_by_side`, pixels.
TITLE_HEIGHT = 20
#: Pixels between panels.
GAP = 4
#: Width of a colour bar's panel (:func:`colour_bar`), pixels.
BAR_WIDTH = 84
#: An error scale's top: this quantile of the errors shown (the largest few are clipped to it).
ERROR_QUANTILE = 0.99


def scan_overlay(rgb: np.ndarray, sparse: np.ndarray, vmin: float, vmax: float,
                 colour_map: str = DEPTH_MAP) -> np.ndarray:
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
    out[mask] = colourise_depth(spread[mask], vmin, vmax, colour_map)  # the hits only: a stream draws one per frame
    return out


def error_image(pred: np.ndarray, gt: np.ndarray, vmax: float) -> np.ndarray:
    """``|pred - gt|`` (metres, ``(H, W)``) in viridis on ``[0, vmax]``; black where ``gt`` has no
    value."""
    valid = np.isfinite(gt) & (gt > 0)
    return colourise(np.abs(pred - np.where(valid, gt, 0)), 0.0, vmax, ERROR_MAP, valid)


def error_scale(pred: Sequence[np.ndarray], gt: np.ndarray) -> float:
    """The top of the error scale of predictions of one frame: the :data:`ERROR_QUANTILE` of
    their errors where ``gt`` has a value (at least 1 cm)."""
    valid = np.isfinite(gt) & (gt > 0)
    errors = np.concatenate([np.abs(p[valid] - gt[valid]) for p in pred]) if valid.any() else np.zeros(1)
    return max(float(np.quantile(errors, ERROR_QUANTILE)), 0.01)


def _ticks(vmin: float, vmax: float, count: int) -> list[float]:
    return [vmin + (vmax - vmin) * k / (count - 1) for k in range(count)]


def colour_bar(height: int, vmin: float, vmax: float, colour_map: str) -> np.ndarray:
    """A vertical colour bar of ``colour_map`` from ``vmin`` (bottom) to ``vmax`` (top), metres,
    with 3 to 5 ticks labelled in metres, on white: ``(height, BAR_WIDTH, 3)`` uint8 RGB."""
    bar = np.full((height, BAR_WIDTH, 3), 255, np.uint8)
    lut = colour_lut(colour_map)
    pad = 5  # room for the top and bottom labels
    span = max(height - 2 * pad, 2)
    levels = np.rint(np.linspace(255, 0, span)).astype(np.int64)  # top row: vmax
    bar[pad:pad + span, 2:14] = lut[levels][:, None, :]
    digits = 2 if vmax - vmin < 2 else 1
    count = 5 if height >= 150 else 3
    for k, value in enumerate(_ticks(vmin, vmax, count)):
        y = pad + span - 1 - round(k * (span - 1) / (count - 1))
        cv2.line(bar, (14, y), (17, y), (0, 0, 0), 1)
        cv2.putText(bar, f"{value:.{digits}f} m", (19, min(max(y + 4, 9), height - 2)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.33, (0, 0, 0), 1, cv2.LINE_AA)
    return bar


def side_by_side(panels: Sequence[np.ndarray | None], titles: Sequence[str]) -> np.ndarray:
    """Panels of one height next to each other, :data:`GAP` white pixels apart, each titled in a
    :data:`TITLE_HEIGHT` strip above it; a ``None`` panel is white space as large as the first
    panel that is one.

    Returns:
        ``(TITLE_HEIGHT + H, sum of the widths + (n - 1) GAP, 3)`` uint8 RGB.
    """
    drawn = [p for p in panels if p is not None]
    if not drawn or len(panels) != len(titles):
        raise MsdpnError("side_by_side needs one title per panel and at least one panel")
    h, w0 = drawn[0].shape[:2]
    widths = [w0 if p is None else p.shape[1] for p in panels]
    canvas = np.full((TITLE_HEIGHT + h, sum(widths) + (len(panels) - 1) * GAP, 3), 255, np.uint8)
    left = 0
    for panel, title, w in zip(panels, titles, widths, strict=True):
        if panel is not None:
            canvas[TITLE_HEIGHT:, left:left + w] = panel
        # shrink the title until it fits its panel
        scale = 0.45
        while scale > 0.2 and cv2.getTextSize(title, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] > w - 4:
            scale -= 0.05
        cv2.putText(canvas, title, (left + 2, TITLE_HEIGHT - 6), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    (0, 0, 0), 1, cv2.LINE_AA)
        left += w + GAP
    return canvas


@dataclass(frozen=True)
class Scale:
    """One colour scale of a row: ``[vmin, vmax]`` metres of ``colour_map``, its bar titled
    ``"<what>, <colour map>"``."""

    vmin: float
    vmax: float
    colour_map: str
    what: str

    def bar(self, height: int) -> tuple[np.ndarray, str]:
        """The bar (:func:`colour_bar`) and its title."""
        return colour_bar(height, self.vmin, self.vmax, self.colour_map), f"{self.what}, {self.colour_map}"


@dataclass(frozen=True)
class Panels:
    """Panels of one size (``None``: white space) with their titles, and the colour bar of the
    scale they are drawn in after them (``None``: no bar)."""

    images: tuple[np.ndarray | None, ...]
    titles: tuple[str, ...]
    scale: Scale | None = None


#: A row of a picture: groups of panels, each followed by its colour bar.
Row = tuple[Panels, ...]


def draw_row(row: Row, factor: int = 1) -> np.ndarray:
    """A row by :func:`side_by_side`, its panels enlarged ``factor`` times (nearest neighbour, so
    that single-pixel laser hits stay single pixels), each group's bar as tall as its panels."""
    images: list[np.ndarray | None] = []
    titles: list[str] = []
    for group in row:
        shown = [p if p is None or factor == 1 else
                 cv2.resize(p, None, fx=factor, fy=factor, interpolation=cv2.INTER_NEAREST) for p in group.images]
        images += shown
        titles += group.titles
        if group.scale is not None:
            bar, title = group.scale.bar(next(p for p in shown if p is not None).shape[0])
            images.append(bar)
            titles.append(title)
    return side_by_side(images, titles)


def preview_row(rgb: np.ndarray, scan: np.ndarray, depth: np.ndarray, gt: np.ndarray | None,
                scale: tuple[float, float], colour_map: str = DEPTH_MAP) -> Row:
    """A prediction's row: RGB | the laser over it | prediction | ground truth (if any), one depth
    scale, its bar; with ground truth, the error and its bar after."""
    lo, hi = scale
    images = [rgb, scan_overlay(rgb, scan, lo, hi, colour_map), colourise_depth(depth, lo, hi, colour_map)]
    titles = ["RGB", "Laser scan", "Prediction"]
    if gt is None:
        return (Panels(tuple(images), tuple(titles), Scale(lo, hi, colour_map, "depth")),)
    images.append(colourise_depth(gt, lo, hi, colour_map))
    titles.append("Ground truth")
    top = error_scale([depth], gt)
    return (Panels(tuple(images), tuple(titles), Scale(lo, hi, colour_map, "depth")),
            Panels((error_image(depth, gt, top),), ("|Prediction - GT|",), Scale(0.0, top, ERROR_MAP, "error")))


def comparison_rows(overlay: np.ndarray, gt: np.ndarray, predictions: Sequence[np.ndarray], names: Sequence[str],
                    scale: tuple[float, float], colour_map: str = DEPTH_MAP, scan_title: str = "RGB + scan") -> list[Row]:
    """One frame of the qualitative comparison, two rows: the image with the laser over it, the
    ground truth and every prediction on one depth scale, with its bar; below each prediction its
    error ``|prediction - ground truth|``, on one error scale, with its bar."""
    lo, hi = scale
    top = error_scale(predictions, gt)
    depths = (overlay, colourise_depth(gt, lo, hi, colour_map), *(colourise_depth(p, lo, hi, colour_map) for p in predictions))
    errors = (None, None, *(error_image(p, gt, top) for p in predictions))
    return [(Panels(depths, (scan_title, "Ground truth", *names), Scale(lo, hi, colour_map, "depth")),),
            (Panels(errors, ("", "", *(f"error, {n}" for n in names)), Scale(0.0, top, ERROR_MAP, "error")),)]


def stack(rows: Sequence[Row], min_width: int = 160) -> np.ndarray:
    """Rows one below the other, :data:`GAP` white pixels apart; panels narrower than
    ``min_width`` are enlarged by a whole factor (:func:`draw_row`)."""
    if not rows:
        raise MsdpnError("a picture needs at least one row")
    first = next(p for p in rows[0][0].images if p is not None)
    factor = max(1, -(-min_width // first.shape[1]))
    strips = [draw_row(row, factor) for row in rows]
    gap = np.full((GAP, strips[0].shape[1], 3), 255, np.uint8)
    return np.concatenate([part for strip in strips for part in (strip, gap)][:-1])


def write_rgb_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write ``(H, W, 3)`` uint8 RGB as a PNG."""
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise MsdpnError(f"{path}: could not write the PNG")
