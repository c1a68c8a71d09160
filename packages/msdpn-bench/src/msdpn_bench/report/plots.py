"""Pictures: the scan study's curves (Fig. 5), per-date curves (Fig. 6), and depth side by side
with its inputs (the previews, and the qualitative comparisons of Figs. 8 and 9).

Depth is coloured with :func:`msdpn_data.colour.colourise_depth` over one range shared by every
panel of a picture (near red, far blue); pixels without a value are black. Sparse laser hits
cover a single pixel each, so they are drawn dilated to 3x3 pixels to be visible, as the paper
does.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from msdpn_core.errors import MsdpnError
from msdpn_data.colour import colourise_depth

if TYPE_CHECKING:
    from msdpn_bench.evaluate import EvalResult
    from msdpn_bench.report.points import SweepPoint

#: Height of the title strip above the panels of :func:`side_by_side`, pixels.
TITLE_HEIGHT = 20
#: Pixels between panels.
GAP = 4

_STYLE = {"proj-d": ("tab:blue", "o"), "ref-d": ("tab:red", "s"), "rgb": ("tab:gray", "^")}


#: The two metrics every curve plot draws, with their axis labels ({units}: the RMSE unit).
_METRICS = (("rmse", "RMSE [{units}] (lower is better)"), ("delta1", "δ1 [%] (higher is better)"))


def _pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend (files, no screen)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib import pyplot as plt

    return plt


def _finish(ax: Any, ylabel: str) -> None:
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def _save(plt: Any, fig: Any, path: str | Path) -> None:
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_sweep(points: Sequence[SweepPoint], rmse_path: str | Path, delta_path: str | Path, *,
               mode: str = "dropout", title: str = "") -> None:
    """Two PNGs like the paper's Fig. 5: RMSE (lower is better) and delta_1 (higher is better)
    against the share of beams kept (``mode="dropout"``) or the degrees between beams
    (``"resolution"``), one line per input method and ref-d reading (not bridged: dashed)."""
    plt = _pyplot()
    units = points[0].metrics.units if points else "m"
    curves = list(dict.fromkeys(p.curve for p in points))
    resolution = mode == "resolution"
    decimated = not resolution and bool(points) and points[0].decimate_deg is not None
    for path, (key, label) in zip((rmse_path, delta_path), _METRICS, strict=True):
        fig, ax = plt.subplots(figsize=(4.8, 3.5), dpi=120)
        for curve in curves:
            mine = sorted((p for p in points if p.curve == curve),
                          key=lambda p: p.decimate_deg if resolution else p.keep_ratio)
            colour, marker = _STYLE.get(mine[0].input_method, ("black", "x"))
            xs = [p.decimate_deg if resolution else 100 * p.keep_ratio for p in mine]
            ax.plot(xs, [getattr(p.metrics, key) for p in mine], "--" if mine[0].bridge is False else "-",
                    color=colour, marker=marker, label=curve)
        ax.set_xlabel("degrees between beams" if resolution
                      else "beams kept after decimation [%]" if decimated else "scan beams kept [%]")
        _finish(ax, label.format(units=units))
        if title:
            ax.set_title(title, fontsize=8)
        _save(plt, fig, path)


def plot_per_sequence(results: dict[str, EvalResult], path: str | Path, title: str = "") -> None:
    """One PNG like the paper's Fig. 6: RMSE (left, lower is better) and delta_1 (right, higher
    is better) per sequence of the split (NCLT's test dates), one line per labelled result."""
    plt = _pyplot()
    sequences = sorted({name for r in results.values() for name in r.by_sequence})
    units = next(iter(results.values())).units if results else "m"
    fig, axes = plt.subplots(1, 2, figsize=(8.0, 3.4), dpi=120)
    for ax, (key, label) in zip(axes, _METRICS, strict=True):
        for name, result in results.items():
            colour, marker = _STYLE.get(result.input_method, ("black", "x"))
            per = result.by_sequence
            ax.plot(range(len(sequences)), [getattr(per[s], key) if s in per else float("nan") for s in sequences],
                    color=colour, marker=marker, label=name)
        ax.set_xticks(range(len(sequences)), sequences, rotation=30, fontsize=7, ha="right")
        _finish(ax, label.format(units=units))
    if title:
        fig.suptitle(title, fontsize=9)
    _save(plt, fig, path)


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
