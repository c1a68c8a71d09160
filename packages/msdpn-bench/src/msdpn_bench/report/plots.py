"""Plots: the scan study's curves (Fig. 5) and per-date curves (Fig. 6), with matplotlib.

The depth pictures (the previews, the qualitative comparisons of Figs. 8 and 9) are drawn by
:mod:`msdpn_bench.pictures`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from msdpn_bench.report.points import curve_name

if TYPE_CHECKING:
    from msdpn_bench.evaluate import EvalResult
    from msdpn_bench.report.points import SweepPoint

_STYLE = {"proj-d": ("tab:blue", "o"), "ref-d": ("tab:red", "s"), "rgb": ("tab:gray", "^")}


#: The two metrics every curve plot draws, with their axis labels ({units}: the RMSE unit).
_METRICS = (("rmse", "RMSE [{units}] (lower is better)"), ("delta1", "δ1 [%] (higher is better)"))


def pyplot() -> Any:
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


#: What the scan-study plots say of ref-d's two readings under random dropout.
BRIDGED_CAPTION = ("ref-d bridged: the kept beams are joined across the dropped ones, as a sparser "
                   "sensor's scan would be; not bridged (dashed): a dropped beam breaks the line like a "
                   "no-return. At 100% no beam is dropped: one point, on both lines.")


def sweep_curves(points: Sequence[SweepPoint]) -> dict[str, list[SweepPoint]]:
    """The lines of a scan-study plot, each listed once: one per input method and ref-d reading.
    A point that has no reading (``bridge`` ``None``: no beam dropped, as at 100%) belongs to
    every reading of its input method, so both ref-d lines start from it."""
    readings: dict[str, list[bool]] = {}
    for p in points:
        if p.bridge is not None and p.bridge not in readings.setdefault(p.input_method, []):
            readings[p.input_method].append(p.bridge)
    curves: dict[str, list[SweepPoint]] = {}
    for p in points:
        for bridge in ([p.bridge] if p.bridge is not None else readings.get(p.input_method) or [None]):
            curves.setdefault(curve_name(p.input_method, bridge), []).append(p)
    return curves


def plot_sweep(points: Sequence[SweepPoint], rmse_path: str | Path, delta_path: str | Path, *,
               mode: str = "dropout", title: str = "") -> None:
    """Two PNGs like the paper's Fig. 5: RMSE (lower is better) and delta_1 (higher is better)
    against the share of beams kept (``mode="dropout"``), the degrees between beams
    (``"resolution"``) or the LiDAR's lines kept (``"lines"``, a log axis), one line per input
    method and ref-d reading (:func:`sweep_curves`; not bridged: dashed), with
    :data:`BRIDGED_CAPTION` under the axes where ref-d has both readings."""
    plt = pyplot()
    units = points[0].metrics.units if points else "m"
    curves = sweep_curves(points)
    decimated = mode == "dropout" and bool(points) and points[0].decimate_deg is not None
    x_of = {"resolution": lambda p: p.decimate_deg, "lines": lambda p: p.lines}.get(mode, lambda p: 100 * p.keep_ratio)
    bridged = any(p.bridge is not None for p in points)
    for path, (key, label) in zip((rmse_path, delta_path), _METRICS, strict=True):
        fig, ax = plt.subplots(figsize=(4.8, 3.9 if bridged else 3.5), dpi=120)
        for curve, mine in curves.items():
            mine = sorted(mine, key=x_of)
            colour, marker = _STYLE.get(mine[0].input_method, ("black", "x"))
            dashed = "(not bridged)" in curve
            ax.plot([x_of(p) for p in mine], [getattr(p.metrics, key) for p in mine], "--" if dashed else "-",
                    color=colour, marker=marker, label=curve)
        if mode == "lines":
            ax.set_xscale("log", base=2)
            ax.set_xticks(sorted({p.lines for p in points}), [str(n) for n in sorted({p.lines for p in points})])
        ax.set_xlabel({"resolution": "degrees between beams", "lines": "LiDAR lines kept"}.get(
            mode, "beams kept after decimation [%]" if decimated else "scan beams kept [%]"))
        _finish(ax, label.format(units=units))
        if title:
            ax.set_title(title, fontsize=8)
        fig.tight_layout()
        if bridged:
            fig.subplots_adjust(bottom=0.3)
            fig.text(0.02, 0.01, BRIDGED_CAPTION, fontsize=6.5, wrap=True, va="bottom", ha="left")
        fig.savefig(path)
        plt.close(fig)


def plot_per_sequence(results: dict[str, EvalResult], path: str | Path, title: str = "") -> None:
    """One PNG like the paper's Fig. 6: RMSE (left, lower is better) and delta_1 (right, higher
    is better) per sequence of the split (NCLT's test dates), one line per labelled result."""
    plt = pyplot()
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
