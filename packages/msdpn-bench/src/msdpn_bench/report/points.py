"""The points of the scan study's curves (Fig. 5) and the files they are written to: one line
per point in ``<mode>.csv``, every point with its settings in ``<mode>.json``."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from msdpn_bench.metrics import DepthMetrics


@dataclass(frozen=True)
class SweepPoint:
    """One input method (and ref-d reading) at one degradation of the scan.

    Attributes:
        input_method: ``"proj-d"`` or ``"ref-d"`` (or ``"rgb"``).
        keep_ratio: share of the (decimated) scan's valid beams kept, in ``[0, 1]``.
        decimate_deg: degrees between beams after decimation, or ``None``.
        bridge: for ref-d under random dropout, whether the kept beams are joined across the
            dropped ones; ``None`` where it makes no difference.
        metrics: the evaluation at that point (units inside).
        checkpoint: the run evaluated.
        lines: the LiDAR's lines that replaced the 2D scan (the lines sweep), else ``None``.
    """

    input_method: str
    keep_ratio: float
    decimate_deg: float | None
    bridge: bool | None
    metrics: DepthMetrics
    checkpoint: str
    lines: int | None = None

    @property
    def curve(self) -> str:
        """The line the point belongs to: ``"proj-d"``, ``"ref-d (bridged)"``, ..."""
        return curve_name(self.input_method, self.bridge)

    def as_row(self) -> dict[str, Any]:
        """The point as one flat record: its settings, every metric, the checkpoint."""
        m = self.metrics
        lines = {} if self.lines is None else {"lines": self.lines}
        return {"input_method": self.input_method, **lines, "keep_ratio": self.keep_ratio,
                "decimate_deg": self.decimate_deg, "bridge": self.bridge, "rmse": m.rmse,
                "rmse_units": m.units, "rel": m.rel, "delta1": m.delta1, "delta2": m.delta2,
                "delta3": m.delta3, "pixels": m.pixels, "images": m.images, "checkpoint": self.checkpoint}


def curve_name(input_method: str, bridge: bool | None) -> str:
    """The curve of an input method in a ref-d reading: ``"proj-d"``, ``"ref-d (bridged)"``..."""
    return input_method if bridge is None else f"{input_method} ({'bridged' if bridge else 'not bridged'})"


def to_csv(points: Sequence[SweepPoint]) -> str:
    """One line per point; raw numbers, units in their own column."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    rows = [p.as_row() for p in points]
    if rows:
        writer.writerow(list(rows[0]))
    for row in rows:
        writer.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v) for v in row.values()])
    return buf.getvalue()


def write_points(points: Sequence[SweepPoint], csv_path: Path, json_path: Path, **about: Any) -> None:
    """``csv_path`` (:func:`to_csv`) and ``json_path``: ``about`` (dataset, model, protocol...)
    and every point."""
    csv_path.write_text(to_csv(points))
    json_path.write_text(json.dumps({**about, "points": [p.as_row() for p in points]}, indent=2) + "\n")
