"""The scan study of the paper's Fig. 5: RMSE and delta_1 as the 2D scan gets sparser.

Two ways to make a scan sparser (``mode``):

- ``"dropout"``: random beam dropout, keeping a share of the valid beams (the paper's Fig. 5).
  The dropout of a frame is seeded by (run seed, frame index): every frame loses the same beams
  for proj-d and ref-d, and a smaller ratio keeps a subset of the beams a larger one keeps.
  ``decimate_deg`` first keeps every k-th beam, k chosen so that beams are that many degrees
  apart, then drops at random.
- ``"resolution"``: decimation to a sensor's angular resolution, e.g. 0.25 deg (a Hokuyo
  UST-20LX), 0.5 and 1.0 deg (an LDS-01): the paper's conclusion about sensors as an experiment.

Two protocols, since the paper does not say which it used:

- evaluate-only (the default): one model per input method, trained on the configuration's
  scans, evaluated at every point;
- ``retrain``: one model per point, trained and evaluated on scans degraded the same way.

ref-d under random dropout has two readings (``DropoutConfig.bridge``): the remaining beams are
joined across the dropped ones (bridged, as a sparser sensor's scan would be joined) or a dropped
beam breaks the polyline like a no-return. Both are computed and drawn, so that neither is hidden
behind a default. Writes ``<mode>.csv``, ``<mode>.json``, ``<mode>_rmse.png`` and
``<mode>_delta1.png``.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from msdpn_core.dropout import decimate_scan
from msdpn_core.errors import GeometryError, MsdpnError
from msdpn_core.inputs import INPUT_METHODS, LASER_INPUT_METHODS
from msdpn_data.datasets import DatasetHandle

from msdpn_bench.config import RunConfig
from msdpn_bench.data import dropout_config
from msdpn_bench.experiments.core import Echo, Experiment, Run
from msdpn_bench.metrics import DepthMetrics

Mode = Literal["dropout", "resolution"]
MODES: tuple[str, ...] = ("dropout", "resolution")
DEFAULT_KEEP_RATIOS = (1.0, 0.75, 0.5, 0.25, 0.1)
#: Degrees between beams: a Hokuyo UST-20LX (0.25), and sparser sensors down to an LDS-01 (1.0).
DEFAULT_RESOLUTIONS = (0.25, 0.5, 1.0)


class SweepError(MsdpnError, ValueError):
    """Bad sweep options: keep ratios, resolutions, input methods, decimation."""


def outputs(mode: str) -> tuple[str, ...]:
    """The files :func:`sweep_dropout` writes in ``mode``."""
    return (f"{mode}.csv", f"{mode}.json", f"{mode}_rmse.png", f"{mode}_delta1.png")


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
    """

    input_method: str
    keep_ratio: float
    decimate_deg: float | None
    bridge: bool | None
    metrics: DepthMetrics
    checkpoint: str

    @property
    def curve(self) -> str:
        """The line the point belongs to: ``"proj-d"``, ``"ref-d (bridged)"``, ..."""
        if self.bridge is None:
            return self.input_method
        return f"{self.input_method} ({'bridged' if self.bridge else 'not bridged'})"

    def as_row(self) -> dict[str, Any]:
        """The point as one flat record: its settings, every metric, the checkpoint."""
        m = self.metrics
        return {"input_method": self.input_method, "keep_ratio": self.keep_ratio,
                "decimate_deg": self.decimate_deg, "bridge": self.bridge, "rmse": m.rmse,
                "rmse_units": m.units, "rel": m.rel, "delta1": m.delta1, "delta2": m.delta2,
                "delta3": m.delta3, "pixels": m.pixels, "images": m.images, "checkpoint": self.checkpoint}


@dataclass(frozen=True)
class Degradation:
    """How the scan of every frame is thinned: ``keep_ratio`` of the beams after decimation to
    ``decimate_deg`` degrees (``None``: no decimation)."""

    keep_ratio: float = 1.0
    decimate_deg: float | None = None

    def config(self, base: RunConfig, bridge: bool) -> RunConfig:
        """``base`` trained on scans degraded this way."""
        data = dataclasses.replace(base.data, keep_ratio=self.keep_ratio, dropout_bridge=bridge,
                                   dropout_mode="random" if self.decimate_deg is None else "decimate",
                                   decimate_deg=self.decimate_deg)
        return base.replace(data=data)


def parse_values(text: str, option: str, low: float, high: float, closed_low: bool = True) -> list[float]:
    """``"1.0,0.5,0.25"`` -> ``[1.0, 0.5, 0.25]``; each in the interval, no repeats."""
    values = []
    for item in (t.strip() for t in text.split(",")):
        try:
            value = float(item)
        except ValueError:
            raise SweepError(f"{option}: {item!r} is not a number (expected e.g. 1.0,0.5,0.25)") from None
        inside = (low <= value if closed_low else low < value) and value <= high
        if not inside or math.isnan(value):
            raise SweepError(f"{option}: {value} is outside {'[' if closed_low else '('}{low:g}, {high:g}]")
        if value in values:
            raise SweepError(f"{option}: {value} is given twice")
        values.append(value)
    return values


def parse_keep_ratios(text: str) -> list[float]:
    """``"1.0,0.5,0.25"`` -> ``[1.0, 0.5, 0.25]``; each in ``[0, 1]``, no repeats."""
    return parse_values(text, "--keep-ratios", 0.0, 1.0)


def parse_resolutions(text: str) -> list[float]:
    """``"0.25,0.5,1.0"`` -> degrees between beams, each in ``(0, 45]``, no repeats."""
    return parse_values(text, "--resolutions", 0.0, 45.0, closed_low=False)


def degradations(mode: str, values: Sequence[float], decimate_deg: float | None = None) -> list[Degradation]:
    """The points of a sweep: keep ratios (``"dropout"``, after ``decimate_deg``) or
    resolutions in degrees (``"resolution"``)."""
    if mode not in MODES:
        raise SweepError(f"--mode: {mode!r} is not one of {', '.join(MODES)}")
    if not values:
        raise SweepError(f"give at least one {'keep ratio' if mode == 'dropout' else 'resolution'}")
    if mode == "resolution":
        return [Degradation(1.0, float(v)) for v in values]
    return [Degradation(float(v), decimate_deg) for v in values]


def check_options(input_methods: Sequence[str], decimate_deg: float | None) -> None:
    """Refuse sweep options no run could use (before any data is read)."""
    for method in input_methods:
        if method not in INPUT_METHODS:
            raise SweepError(f"--input-methods: {method!r} is not one of {', '.join(INPUT_METHODS)}")
    if decimate_deg is not None and not (math.isfinite(decimate_deg) and decimate_deg > 0):
        raise SweepError(f"--decimate-deg: expected a positive angle in degrees, got {decimate_deg}")


def readings(input_method: str, point: Degradation, base: RunConfig) -> list[bool | None]:
    """The ref-d readings a point has: bridged and not, where random dropout removes beams;
    elsewhere one (``None``: the base configuration's, which then makes no difference)."""
    if input_method == "ref-d" and point.keep_ratio < 1.0:
        return [True, False]
    return [None]


@dataclass(frozen=True)
class Evaluation:
    """One point of the plan: which run is evaluated on which scans."""

    run: Run
    input_method: str
    point: Degradation
    bridge: bool | None


def plan(exp: Experiment, base: RunConfig, points: Sequence[Degradation], input_methods: Sequence[str], *,
         model: str | None = None, retrain: bool = False) -> list[Evaluation]:
    """Every evaluation of the study, with the run each needs (runs shared where they can be)."""
    name = model or base.model
    evaluations = []
    for method in input_methods:
        trained_once = exp.plan(base.for_run(name, method))
        for point in points:
            for bridge in readings(method, point, base):
                run = trained_once
                if retrain:
                    kept = base.data.dropout_bridge if bridge is None else bridge
                    run = exp.plan(point.config(base.for_run(name, method), kept))
                evaluations.append(Evaluation(run, method, point, bridge))
    return evaluations


def dry_run(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, mode: Mode = "dropout",
            values: Sequence[float] = DEFAULT_KEEP_RATIOS, input_methods: Sequence[str] = LASER_INPUT_METHODS,
            model: str | None = None, decimate_deg: float | None = None, retrain: bool = False,
            cache: str | Path | None = None) -> list[dict]:
    """The plan of :func:`sweep_dropout`, one entry per run (with how many points it is
    evaluated at); nothing runs."""
    check_options(input_methods, decimate_deg)
    exp = Experiment(dataset, out, cache=cache)
    evaluations = plan(exp, base, degradations(mode, values, decimate_deg), input_methods, model=model,
                       retrain=retrain)
    runs = {e.run.folder: e.run for e in evaluations}
    counts = {folder: sum(e.run.folder == folder for e in evaluations) for folder in runs}
    return [{**exp.plan_entry(run, _describe(run, base), counts[folder]), "evaluations": counts[folder]}
            for folder, run in runs.items()]


def sweep_dropout(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, mode: Mode = "dropout",
                  values: Sequence[float] = DEFAULT_KEEP_RATIOS,
                  input_methods: Sequence[str] = LASER_INPUT_METHODS, model: str | None = None,
                  decimate_deg: float | None = None, retrain: bool = False, cache: str | Path | None = None,
                  device: str = "auto", progress: bool = True, echo: Echo = print) -> list[SweepPoint]:
    """Train (or reuse) the study's runs, evaluate every point, write the CSV, JSON and plots.

    Args:
        base: the configuration; ``model`` overrides its ``model``.
        dataset: the dataset (:func:`msdpn_data.datasets.open_dataset`).
        out: the output folder; runs go to ``cache`` (default ``<out>/runs``).
        mode: ``"dropout"`` (``values`` are keep ratios) or ``"resolution"`` (degrees).
        decimate_deg: in dropout mode, keep every k-th beam first, this many degrees apart.
        retrain: one model per point instead of one per input method.
        device: where the runs are evaluated (``"auto"``: CUDA when present).
    """
    from msdpn_bench.report.plots import plot_sweep

    check_options(input_methods, decimate_deg)
    points = degradations(mode, values, decimate_deg)
    for deg in {p.decimate_deg for p in points if p.decimate_deg is not None}:
        check_decimation(dataset, math.radians(deg), "--resolutions" if mode == "resolution" else "--decimate-deg")
    exp = Experiment(dataset, out, cache=cache, progress=progress, echo=echo, device=device)
    evaluations = plan(exp, base, points, input_methods, model=model, retrain=retrain)
    runs = list({e.run.folder: e.run for e in evaluations}.values())
    for i, run in enumerate(runs, 1):
        exp.train(run, f"[{i}/{len(runs)}] {_describe(run, base)}")
    results: list[SweepPoint] = []
    for e in evaluations:
        bridge = base.data.dropout_bridge if e.bridge is None else e.bridge
        m = exp.evaluate(e.run, dropout=dropout_config(e.point.config(e.run.config, bridge))).overall
        results.append(SweepPoint(e.input_method, e.point.keep_ratio, e.point.decimate_deg, e.bridge, m,
                                  str(e.run.checkpoint)))
        echo(f"{results[-1].curve} {_point_label(e.point, mode)}: RMSE {m.rmse:.4g} {m.units}, d1 {m.delta1:.2f}%")
    csv_path, json_path, rmse_png, delta_png = (exp.path(name) for name in outputs(mode))
    csv_path.write_text(to_csv(results))
    name = model or base.model
    json_path.write_text(json.dumps(
        {"dataset": dataset.identity, "model": name, "split": base.data.eval_split, "mode": mode,
         "protocol": "retrain" if retrain else "evaluate-only", "rmse_units": dataset.depth_units,
         "delta_units": "%", "decimate_deg": decimate_deg, "points": [p.as_row() for p in results]},
        indent=2) + "\n")
    protocol = "one model per point" if retrain else "trained on full scans"
    title = f"{dataset.name}, {name}, {protocol}" + (f", decimated to {decimate_deg:g} deg" if decimate_deg else "")
    plot_sweep(results, rmse_png, delta_png, mode=mode, title=title)
    return results


def _describe(run: Run, base: RunConfig) -> str:
    d = run.config.data
    if d == base.data:
        return f"{run.model} {run.input_method}"
    thinned = f"{d.decimate_deg:g} deg, " if d.dropout_mode == "decimate" else ""
    bridged = "" if run.input_method != "ref-d" or d.keep_ratio >= 1 else (", bridged" if d.dropout_bridge else ", not bridged")
    return f"{run.model} {run.input_method} ({thinned}keep {d.keep_ratio:g}{bridged})"


def _point_label(point: Degradation, mode: str) -> str:
    if mode == "resolution":
        return f"at {point.decimate_deg:g} deg"
    return f"keep {point.keep_ratio:g}"


def check_decimation(dataset: DatasetHandle, increment: float, option: str) -> None:
    """Refuse, before any training, a decimation finer than some sequence's laser."""
    store = dataset.open()
    try:
        for sequence in store.sequences:
            first = store.indices(sequence=sequence)
            if first.size:
                try:
                    decimate_scan(store.read(int(first[0]), ("scan",))["scan"], increment)
                except GeometryError as exc:
                    raise SweepError(f"{dataset.path} (sequence {sequence}): {option}: {exc}") from None
    finally:
        store.close()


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

