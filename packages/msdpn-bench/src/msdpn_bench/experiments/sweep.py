"""The scan dropout study: RMSE and delta_1 against the share of the scan's beams kept.

One model is trained per input method (or reused from the cache, as ``compare`` does), on the
run configuration's scans, then evaluated once per keep ratio with a
:class:`~msdpn_data.views.DropoutConfig` whose random beam dropout is seeded by (run seed, frame
index): every frame loses the same beams for proj-d and ref-d, and, because a smaller ratio keeps
a prefix of the same permutation, the beams kept at 0.25 are a subset of those kept at 0.5.
Decimation mode first keeps every k-th beam (``decimate_deg``, e.g. 1.0 to emulate an LDS-01
from a 0.25 deg UST-20LX), then drops at random. Writes ``dropout.csv``, ``dropout.json``,
``dropout_rmse.png`` and ``dropout_delta1.png`` into the output folder.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from msdpn_core.dropout import decimate_scan
from msdpn_core.errors import GeometryError, MsdpnError
from msdpn_core.inputs import INPUT_METHODS, LASER_INPUT_METHODS
from msdpn_data.datasets import DatasetHandle
from msdpn_data.views import DropoutConfig

from msdpn_bench.config import RunConfig
from msdpn_bench.experiments.core import Echo, Experiment
from msdpn_bench.metrics import DepthMetrics

#: The files :func:`sweep_dropout` writes.
OUTPUTS = ("dropout.csv", "dropout.json", "dropout_rmse.png", "dropout_delta1.png")
DEFAULT_KEEP_RATIOS = (1.0, 0.75, 0.5, 0.25, 0.1)


class SweepError(MsdpnError, ValueError):
    """Bad sweep options: keep ratios, input methods, decimation."""


@dataclass(frozen=True)
class SweepPoint:
    """One model at one keep ratio.

    Attributes:
        input_method: ``"proj-d"`` or ``"ref-d"``.
        keep_ratio: share of the (decimated) scan's valid beams kept, in ``[0, 1]``.
        decimate_deg: degrees between beams after decimation, or ``None``.
        metrics: the evaluation at that ratio (units inside).
        checkpoint: the run evaluated.
    """

    input_method: str
    keep_ratio: float
    decimate_deg: float | None
    metrics: DepthMetrics
    checkpoint: str

    def as_row(self) -> dict[str, Any]:
        """The point as one flat record: its settings, every metric, the checkpoint."""
        m = self.metrics
        return {"input_method": self.input_method, "keep_ratio": self.keep_ratio,
                "decimate_deg": self.decimate_deg, "rmse": m.rmse, "rmse_units": m.units, "rel": m.rel,
                "delta1": m.delta1, "delta2": m.delta2, "delta3": m.delta3, "pixels": m.pixels,
                "images": m.images, "checkpoint": self.checkpoint}


def parse_keep_ratios(text: str) -> list[float]:
    """``"1.0,0.5,0.25"`` -> ``[1.0, 0.5, 0.25]``; each in ``[0, 1]``, no repeats."""
    ratios = []
    for item in (t.strip() for t in text.split(",")):
        try:
            value = float(item)
        except ValueError:
            raise SweepError(f"--keep-ratios: {item!r} is not a number (expected e.g. 1.0,0.5,0.25)") from None
        if not 0.0 <= value <= 1.0 or math.isnan(value):
            raise SweepError(f"--keep-ratios: {value} is outside [0, 1]")
        if value in ratios:
            raise SweepError(f"--keep-ratios: {value} is given twice")
        ratios.append(value)
    return ratios


def sweep_dropout(base: RunConfig, dataset: DatasetHandle, out: str | Path, *,
                  keep_ratios: Sequence[float] = DEFAULT_KEEP_RATIOS,
                  input_methods: Sequence[str] = LASER_INPUT_METHODS, model: str | None = None,
                  decimate_deg: float | None = None, cache: str | Path | None = None,
                  device: str = "auto", progress: bool = True, echo: Echo = print) -> list[SweepPoint]:
    """Train (or reuse) one run per input method, evaluate each at every keep ratio, write
    the CSV, JSON and the two plots.

    Args:
        base: the configuration; ``model`` overrides its ``model``.
        dataset: the dataset (:func:`msdpn_data.datasets.open_dataset`).
        out: the output folder; runs go to ``cache`` (default ``<out>/runs``).
        keep_ratios: shares of beams kept, each in ``[0, 1]``.
        decimate_deg: keep every k-th beam first, k chosen so beams are this many degrees apart.
        device: where the runs are evaluated (``"auto"``: CUDA when present).
    """
    from msdpn_bench.report.plots import plot_sweep

    check_options(keep_ratios, input_methods, decimate_deg)
    if decimate_deg is not None:
        _check_decimation(dataset, math.radians(decimate_deg))
    exp = Experiment(dataset, out, cache=cache, progress=progress, echo=echo, device=device)
    name = model or base.model
    runs = exp.plan_grid(base, [name], input_methods)
    points: list[SweepPoint] = []
    for i, run in enumerate(runs, 1):
        what = f"[{i}/{len(runs)}] {run.model} {run.input_method}"
        exp.train(run, what)
        for ratio in keep_ratios:
            dropout = DropoutConfig(mode="random" if decimate_deg is None else "decimate", keep_ratio=ratio,
                                    target_increment=None if decimate_deg is None else math.radians(decimate_deg),
                                    seed=run.config.seed, bridge=base.data.dropout_bridge)
            m = exp.evaluate(run, dropout=dropout).overall
            points.append(SweepPoint(run.input_method, ratio, decimate_deg, m, str(run.checkpoint)))
            echo(f"{what} keep {ratio:g}: RMSE {m.rmse:.4g} {m.units}, d1 {m.delta1:.2f}%")
    (exp.out / "dropout.csv").write_text(to_csv(points))
    (exp.out / "dropout.json").write_text(json.dumps(
        {"dataset": dataset.identity, "model": name, "split": base.data.eval_split,
         "rmse_units": dataset.depth_units, "delta_units": "%", "decimate_deg": decimate_deg,
         "points": [p.as_row() for p in points]}, indent=2) + "\n")
    title = f"{dataset.name}, {name}" + (f", scans decimated to {decimate_deg:g} deg" if decimate_deg else "")
    plot_sweep(points, exp.out / "dropout_rmse.png", exp.out / "dropout_delta1.png", title=title)
    return points


def check_options(keep_ratios: Sequence[float], input_methods: Sequence[str], decimate_deg: float | None) -> None:
    """Refuse sweep options no run could use (before any data is read)."""
    if not keep_ratios:
        raise SweepError("--keep-ratios: give at least one keep ratio")
    for method in input_methods:
        if method not in INPUT_METHODS:
            raise SweepError(f"--input-methods: {method!r} is not one of {', '.join(INPUT_METHODS)}")
    if decimate_deg is not None and not (math.isfinite(decimate_deg) and decimate_deg > 0):
        raise SweepError(f"--decimate-deg: expected a positive angle in degrees, got {decimate_deg}")


def _check_decimation(dataset: DatasetHandle, increment: float) -> None:
    """Refuse, before any training, a decimation finer than some sequence's laser."""
    store = dataset.open()
    try:
        for sequence in store.sequences:
            first = store.indices(sequence=sequence)
            if first.size:
                try:
                    decimate_scan(store.read(int(first[0]), ("scan",))["scan"], increment)
                except GeometryError as exc:
                    raise SweepError(f"{dataset.path} (sequence {sequence}): --decimate-deg: {exc}") from None
    finally:
        store.close()


def to_csv(points: Sequence[SweepPoint]) -> str:
    """One line per (input method, keep ratio); raw numbers, units in their own column."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    rows = [p.as_row() for p in points]
    if rows:
        writer.writerow(list(rows[0]))
    for row in rows:
        writer.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v) for v in row.values()])
    return buf.getvalue()
