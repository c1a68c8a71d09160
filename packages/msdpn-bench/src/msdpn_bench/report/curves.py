"""Learning curves: every row of an experiment at every training budget, as ``curves.csv``,
``curves.json`` and ``curves.png`` (RMSE against training samples, one line per row, log x).

A point of a curve is one run seen at that many samples, with that run's schedule
(:mod:`msdpn_bench.experiments.runner`); with several seeds its metrics are their mean, and the
JSON keeps each seed's.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from msdpn_bench.metrics import SPREAD_KEYS, DepthMetrics
from msdpn_bench.report.plots import pyplot


@dataclass(frozen=True)
class CurvePoint:
    """One row at one budget.

    Attributes:
        row: the row's name, e.g. ``"2-conv"`` or ``"msdpn ref-d"``.
        budget: the multiple of the configuration's training samples.
        steps, samples: how far the run had trained (samples = steps x batch).
        train_s: training wall time to that step, seconds (the mean over seeds).
        metrics: the evaluation there (a mean over seeds, with their spread).
    """

    row: str
    budget: float
    steps: int
    samples: int
    train_s: float
    metrics: DepthMetrics

    def as_row(self) -> dict[str, Any]:
        """The point as one flat record: where it is, every metric (and its spread over seeds)."""
        m = self.metrics
        record: dict[str, Any] = {"row": self.row, "budget": self.budget, "steps": self.steps,
                                  "samples": self.samples, "train_s": round(self.train_s, 3)}
        record |= {key: getattr(m, key) for key in SPREAD_KEYS}
        record |= {f"{key}_std": m.std(key) for key in SPREAD_KEYS}
        return record | {"rmse_units": m.units, "seeds": max(1, len(m.seeds))}


def curves_files(prefix: str = "") -> tuple[str, ...]:
    """The files :func:`write_curves` writes: ``<prefix>curves.{csv,json,png}``."""
    return tuple(f"{prefix}curves.{ext}" for ext in ("csv", "json", "png"))


def write_curves(points: Sequence[CurvePoint], folder: Path, prefix: str = "", title: str = "") -> tuple[str, ...]:
    """Write the curves into ``folder``; returns the file names."""
    names = curves_files(prefix)
    folder.mkdir(parents=True, exist_ok=True)
    rows = [p.as_row() for p in points]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    if rows:
        writer.writerow(list(rows[0]))
    for row in rows:
        writer.writerow([repr(v) if isinstance(v, float) else v for v in row.values()])
    (folder / names[0]).write_text(buf.getvalue())
    (folder / names[1]).write_text(json.dumps(
        {"title": title, "points": [r | {"metrics": p.metrics.as_dict()} for r, p in zip(rows, points, strict=True)]},
        indent=2) + "\n")
    plot_curves(points, folder / names[2], title)
    return names


def read_curves(path: str | Path) -> tuple[list[CurvePoint], str]:
    """The points and title of a ``curves.json`` that :func:`write_curves` wrote."""
    data = json.loads(Path(path).read_text())
    points = [CurvePoint(p["row"], p["budget"], p["steps"], p["samples"], p["train_s"],
                         DepthMetrics.from_dict(p["metrics"])) for p in data["points"]]
    return points, data["title"]


def plot_curves(points: Sequence[CurvePoint], path: Path, title: str) -> None:
    """``curves.png``: RMSE against training samples (log x), one line per row, its seed spread
    shaded."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.6, 3.8), dpi=120)
    for row in dict.fromkeys(p.row for p in points):
        mine = sorted((p for p in points if p.row == row), key=lambda p: p.samples)
        xs, ys = [p.samples for p in mine], [p.metrics.rmse for p in mine]
        spread = [p.metrics.std("rmse") for p in mine]
        line = ax.plot(xs, ys, marker="o", label=row)[0]
        if any(spread):
            ax.fill_between(xs, [y - s for y, s in zip(ys, spread, strict=True)],
                            [y + s for y, s in zip(ys, spread, strict=True)], color=line.get_color(), alpha=0.15)
    ax.set_xscale("log")
    ax.set_xlabel("training samples seen")
    units = points[0].metrics.units if points else "m"
    ax.set_ylabel(f"RMSE [{units}] (lower is better)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
