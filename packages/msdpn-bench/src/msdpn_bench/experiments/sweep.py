"""The scan study of the paper's Fig. 5: RMSE and delta_1 as the 2D scan gets sparser, and the
depth-completion protocol beside it: as a multi-line LiDAR keeps fewer of its lines.

Three ways to make the laser sparser (``mode``):

- ``"dropout"``: random beam dropout, keeping a share of the valid beams (the paper's Fig. 5).
  The dropout of a frame is seeded by (run seed, frame index): every frame loses the same beams
  for proj-d and ref-d, and a smaller ratio keeps a subset of the beams a larger one keeps.
  ``decimate_deg`` first keeps every k-th beam, k chosen so that beams are that many degrees
  apart, then drops at random.
- ``"resolution"``: decimation to a sensor's angular resolution, e.g. 0.25 deg (a Hokuyo
  UST-20LX), 0.5 and 1.0 deg (an LDS-01): the paper's conclusion about sensors as an experiment.
- ``"lines"``: instead of the 2D scan, N lines of the store's multi-line LiDAR (``--lines
  1,4,16,64``, the counts depth-completion work reports; :mod:`msdpn_data.lines`), kept by one
  recipe (``line_protocol``, default ``rings``). proj-d only: ref-d extrudes one scan line.

Two protocols, since the paper does not say which it used:

- evaluate-only (the default): one model per input method, trained on the configuration's
  scans, evaluated at every point;
- ``retrain``: one model per point, trained and evaluated on scans degraded the same way.

ref-d under random dropout has two readings (``DropoutConfig.bridge``): the remaining beams are
joined across the dropped ones (bridged, as a sparser sensor's scan would be joined) or a dropped
beam breaks the polyline like a no-return. Both are computed and drawn, so that neither is hidden
behind a default. Writes ``<mode>.csv``, ``<mode>.json``, ``<mode>_rmse.png`` and
``<mode>_delta1.png``. The paper's study, as ``reproduce`` runs it, is
:mod:`~msdpn_bench.experiments.scan_study`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from msdpn_core.dropout import decimate_scan
from msdpn_core.errors import GeometryError, MsdpnError
from msdpn_core.inputs import INPUT_METHODS, LASER_INPUT_METHODS
from msdpn_core.lines import LINE_PROTOCOLS
from msdpn_data.handle import DatasetHandle

from msdpn_bench import run_views
from msdpn_bench.config import RunConfig
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.plan import Evaluation, Measured, Plan, Run
from msdpn_bench.experiments.registry import Context
from msdpn_bench.experiments.runner import Echo
from msdpn_bench.report.plots import plot_sweep
from msdpn_bench.report.points import SweepPoint, curve_name, write_points
from msdpn_bench.run_views import dropout_config

Mode = Literal["dropout", "resolution", "lines"]
MODES: tuple[str, ...] = ("dropout", "resolution", "lines")
DEFAULT_KEEP_RATIOS = (1.0, 0.75, 0.5, 0.25, 0.1)
#: Degrees between beams: a Hokuyo UST-20LX (0.25), and sparser sensors down to an LDS-01 (1.0).
DEFAULT_RESOLUTIONS = (0.25, 0.5, 1.0)


class SweepError(MsdpnError, ValueError):
    """Bad sweep options: keep ratios, resolutions, input methods, decimation."""


def outputs(mode: str) -> tuple[str, ...]:
    """The files :func:`sweep_dropout` writes in ``mode``."""
    return (f"{mode}.csv", f"{mode}.json", f"{mode}_rmse.png", f"{mode}_delta1.png")


@dataclass(frozen=True)
class Degradation:
    """How the scan of every frame is thinned: ``keep_ratio`` of the beams after decimation to
    ``decimate_deg`` degrees (``None``: no decimation); or, with ``lines``, the 2D scan replaced
    by that many lines of the LiDAR, kept by ``line_protocol``."""

    keep_ratio: float = 1.0
    decimate_deg: float | None = None
    lines: int | None = None
    line_protocol: str | None = None

    def config(self, base: RunConfig, bridge: bool) -> RunConfig:
        """``base`` trained on scans degraded this way."""
        if self.lines is not None:
            return base.replace(data=dataclasses.replace(base.data, lines=self.lines, line_protocol=self.line_protocol))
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


def parse_lines(text: str) -> list[int]:
    """``"1,4,16,64"`` -> ``[1, 4, 16, 64]``; each a whole number from 1 to 254, no repeats."""
    values = parse_values(text, "--lines", 1.0, 254.0)
    for value in values:
        if value != int(value):
            raise SweepError(f"--lines: {value:g} is not a whole number of lines")
    return [int(v) for v in values]


def degradations(mode: str, values: Sequence[float], decimate_deg: float | None = None,
                 line_protocol: str | None = None) -> list[Degradation]:
    """The points of a sweep: keep ratios (``"dropout"``, after ``decimate_deg``), resolutions
    in degrees (``"resolution"``) or line counts (``"lines"``, kept by ``line_protocol``)."""
    if mode not in MODES:
        raise SweepError(f"--mode: {mode!r} is not one of {', '.join(MODES)}")
    if not values:
        raise SweepError(f"give at least one {dict(dropout='keep ratio', resolution='resolution', lines='line count')[mode]}")
    if mode == "resolution":
        return [Degradation(1.0, float(v)) for v in values]
    if mode == "lines":
        return [Degradation(lines=int(v), line_protocol=line_protocol) for v in values]
    return [Degradation(float(v), decimate_deg) for v in values]


def check_options(input_methods: Sequence[str], decimate_deg: float | None, mode: str = "dropout",
                  line_protocol: str | None = None) -> None:
    """Refuse sweep options no run could use (before any data is read)."""
    for method in input_methods:
        if method not in INPUT_METHODS:
            raise SweepError(f"--input-methods: {method!r} is not one of {', '.join(INPUT_METHODS)}")
    if decimate_deg is not None and not (math.isfinite(decimate_deg) and decimate_deg > 0):
        raise SweepError(f"--decimate-deg: expected a positive angle in degrees, got {decimate_deg}")
    if mode == "lines" and "ref-d" in input_methods:
        raise SweepError("--mode lines: ref-d extrudes one scan line and takes no LiDAR lines; use "
                         "--input-methods proj-d (or rgb)")
    if mode == "lines" and decimate_deg is not None:
        raise SweepError("--mode lines: --decimate-deg thins the 2D scan, which the lines replace")
    if line_protocol is not None and mode != "lines":
        raise SweepError(f"--line-protocol chooses the lines of --mode lines, not of --mode {mode}")
    if line_protocol is not None and line_protocol not in LINE_PROTOCOLS:
        raise SweepError(f"--line-protocol: {line_protocol!r} is not one of {', '.join(LINE_PROTOCOLS)}")


def readings(input_method: str, point: Degradation) -> list[bool | None]:
    """The ref-d readings a point has: bridged and not, where random dropout removes beams;
    elsewhere one (``None``: the base configuration's, which then makes no difference)."""
    if input_method == "ref-d" and point.keep_ratio < 1.0:
        return [True, False]
    return [None]


@dataclass(frozen=True)
class Point:
    """What the sweep knows of one evaluation of its plan: an input method at a point, in a
    ref-d reading."""

    input_method: str
    degradation: Degradation
    bridge: bool | None


def default_input_methods(mode: str) -> tuple[str, ...]:
    """The curves of a sweep in ``mode`` by default: proj-d and ref-d; proj-d alone for lines."""
    return ("proj-d",) if mode == "lines" else LASER_INPUT_METHODS


class Sweep(registry.Experiment):
    """RMSE and delta_1 at every point of the scan's thinning (see the module docstring);
    the arguments are :func:`sweep_dropout`'s."""

    protocols = ("indoor",)

    def __init__(self, mode: Mode = "dropout", values: Sequence[float] = DEFAULT_KEEP_RATIOS,
                 input_methods: Sequence[str] | None = None, model: str | None = None,
                 decimate_deg: float | None = None, line_protocol: str | None = None) -> None:
        input_methods = tuple(input_methods or default_input_methods(mode))
        check_options(input_methods, decimate_deg, mode, line_protocol)
        self.mode, self.input_methods, self.model, self.decimate_deg = mode, input_methods, model, decimate_deg
        self.line_protocol = line_protocol
        self.points = degradations(mode, values, decimate_deg, line_protocol)

    def points_for(self, ctx: Context) -> list[Degradation]:
        """The points this sweep evaluates on the context's dataset."""
        return self.points

    def check(self, dataset: DatasetHandle, points: Sequence[Degradation], base: RunConfig | None = None) -> None:
        """Refuse, before any training, a decimation finer than some sequence's laser, and lines
        that the evaluation split's sequences cannot give (no LiDAR, a recipe they cannot take)."""
        option = "--resolutions" if self.mode == "resolution" else "--decimate-deg"
        for deg in {p.decimate_deg for p in points if p.decimate_deg is not None}:
            check_decimation(dataset, math.radians(deg), option)
        for point in points if base is not None else ():
            if point.lines is not None:  # the views check each sequence's LiDAR; no frame is read
                for method in self.input_methods:
                    cfg = point.config(base.replace(input_method=method), base.data.dropout_bridge)
                    run_views.view(cfg, dataset, cfg.data.eval_split, train=False).close()

    def plan(self, ctx: Context) -> Plan:
        points = self.points_for(ctx)
        self.check(ctx.dataset, points, ctx.base)
        base, runner = ctx.base, ctx.runner
        name = self.model or base.model
        runs: dict[Path, tuple[str, Run]] = {}
        evaluations = []
        for method in self.input_methods:
            trained_once = runner.plan_run(base.for_run(name, method))
            for point in points:
                for bridge in readings(method, point):
                    kept = base.data.dropout_bridge if bridge is None else bridge
                    run = runner.plan_run(point.config(trained_once.config, kept)) if ctx.retrain else trained_once
                    runs.setdefault(run.folder, (_describe(run, base), run))
                    dropout = dropout_config(point.config(run.config, kept))
                    label = f"{curve_name(method, bridge)} {_point_label(point, self.mode)}"
                    evaluations.append(Evaluation(label, run, dropout, Point(method, point, bridge),
                                                  lines=point.lines, line_protocol=point.line_protocol))
        return Plan(list(runs.values()), evaluations)

    @property
    def stem(self) -> str:
        return self.mode

    def value(self, ctx: Context, measured: Sequence[Measured]) -> list[SweepPoint]:
        points = []
        for m in measured:
            p: Point = m.evaluation.about
            points.append(SweepPoint(p.input_method, p.degradation.keep_ratio, p.degradation.decimate_deg,
                                     p.bridge, m.result.overall, str(m.run.checkpoint), p.degradation.lines))
        return points

    def write(self, ctx: Context, measured: Sequence[Measured], points: list[SweepPoint]) -> tuple[str, ...]:
        runner, name = ctx.runner, self.model or ctx.base.model
        csv_path, json_path, rmse_png, delta_png = (runner.path(f) for f in outputs(self.mode))
        lines = {"line_protocol": self.line_protocol or "rings"} if self.mode == "lines" else {}
        write_points(points, csv_path, json_path, dataset=ctx.dataset.identity, model=name,
                     split=ctx.base.data.eval_split, mode=self.mode,
                     protocol="retrain" if ctx.retrain else "evaluate-only", rmse_units=ctx.dataset.depth_units,
                     delta_units="%", decimate_deg=self.decimate_deg, **lines)
        protocol = "one model per point" if ctx.retrain else "trained on full scans"
        if self.mode == "lines" and not ctx.retrain:
            protocol = f"trained on {_input_of(ctx.base)}"
        decimated = f", decimated to {self.decimate_deg:g} deg" if self.decimate_deg else ""
        recipe = f", lines by {self.line_protocol or 'rings'}" if self.mode == "lines" else ""
        plot_sweep(points, rmse_png, delta_png, mode=self.mode,
                   title=f"{ctx.dataset.name}, {name}, {protocol}{decimated}{recipe}")
        return outputs(self.mode)


def sweep_dropout(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, mode: Mode = "dropout",
                  values: Sequence[float] = DEFAULT_KEEP_RATIOS,
                  input_methods: Sequence[str] | None = None, model: str | None = None,
                  decimate_deg: float | None = None, retrain: bool = False, cache: str | Path | None = None,
                  device: str = "auto", progress: bool = True, echo: Echo = print,
                  budgets: Sequence[float] = (), line_protocol: str | None = None) -> list[SweepPoint]:
    """Train (or reuse) the study's runs, evaluate every point, write the CSV, JSON and plots.

    Args:
        base: the configuration; ``model`` overrides its ``model``.
        dataset: the dataset (:func:`msdpn_data.catalog.open_dataset`).
        out: the output folder; runs go to ``cache`` (default ``<out>/runs``).
        mode: ``"dropout"`` (``values`` are keep ratios), ``"resolution"`` (degrees) or
            ``"lines"`` (line counts of the LiDAR).
        values: the points of the sweep.
        input_methods: the curves' input methods (default: proj-d and ref-d; proj-d for lines).
        model: the model (default: the configuration's).
        decimate_deg: in dropout mode, keep every k-th beam first, this many degrees apart.
        retrain: one model per point instead of one per input method.
        device: where the runs are evaluated (``"auto"``: CUDA when present).
        progress: progress bars.
        echo: where the one-line progress reports go.
        budgets: training budgets (learning curves of every point, ``curves.*``).
        line_protocol: which lines the ``"lines"`` mode keeps (default: ``rings``).
    """
    sweep = Sweep(mode, values, input_methods, model, decimate_deg, line_protocol)
    ctx = registry.context(base, dataset, out, cache=cache, retrain=retrain, progress=progress, echo=echo,
                           device=device, budgets=budgets)
    return registry.run(sweep, ctx).value


def _input_of(cfg: RunConfig) -> str:
    """What a run's laser input is: its N lines, or the 2D scan."""
    d = cfg.data
    return f"{d.lines} lines ({d.line_protocol or 'rings'})" if d.lines is not None else "the 2D scan"


def _describe(run: Run, base: RunConfig) -> str:
    d = run.config.data
    if d == base.data:
        return f"{run.model} {run.input_method}"
    if d.lines is not None:
        return f"{run.model} {run.input_method} ({_input_of(run.config)})"
    thinned = f"{d.decimate_deg:g} deg, " if d.dropout_mode == "decimate" else ""
    bridged = "" if run.input_method != "ref-d" or d.keep_ratio >= 1 else (", bridged" if d.dropout_bridge else ", not bridged")
    return f"{run.model} {run.input_method} ({thinned}keep {d.keep_ratio:g}{bridged})"


def _point_label(point: Degradation, mode: str) -> str:
    if mode == "lines":
        return f"{point.lines} lines"
    if mode == "resolution":
        return f"at {point.decimate_deg:g} deg"
    return f"keep {point.keep_ratio:g}"


def check_decimation(dataset: DatasetHandle, increment: float, option: str) -> None:
    """Refuse, before any training, a decimation finer than some sequence's laser."""
    store = dataset.store
    for sequence in store.sequences:
        first = store.indices(sequence=sequence)
        if first.size:
            try:
                decimate_scan(store.read(int(first[0]), ("scan",))["scan"], increment)
            except GeometryError as exc:
                raise SweepError(f"{dataset.path} (sequence {sequence}): {option}: {exc}") from None
