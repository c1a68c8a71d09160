"""Plots: the scan study's curves (Fig. 5) and per-date curves (Fig. 6), with matplotlib.

The depth pictures (the previews, the qualitative comparisons of Figs. 8 and 9) are drawn by
:mod:`msdpn_bench.pictures`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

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


def plot_sweep(points: Sequence[SweepPoint], rmse_path: str | Path, delta_path: str | Path, *,
               mode: str = "dropout", title: str = "") -> None:
    """Two PNGs like the paper's Fig. 5: RMSE (lower is better) and delta_1 (higher is better)
    against the share of beams kept (``mode="dropout"``) or the degrees between beams
    (``"resolution"``), one line per input method and ref-d reading (not bridged: dashed)."""
    plt = pyplot()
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
