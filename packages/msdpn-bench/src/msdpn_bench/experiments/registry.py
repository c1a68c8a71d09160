"""The experiment registry: every table and figure that ``msdpn-bench reproduce`` makes.

An experiment is an :class:`Experiment` registered with :func:`register`. It says

- on which protocols it applies (:mod:`msdpn_bench.protocols`: ``"indoor"``, ``"kitti"``,
  ``"nclt"``) and what it is called there (``"Table III"``, ``"Table IV"``);
- which runs and evaluations it needs (:meth:`Experiment.plan`, a
  :class:`~msdpn_bench.experiments.plan.Plan`), which the
  :class:`~msdpn_bench.experiments.runner.Runner` trains or reuses and evaluates;
- how the measurements become its rows (:meth:`Experiment.value`) and its files
  (:meth:`Experiment.write`, through :mod:`msdpn_bench.report`), and its section of
  ``report.md`` (:meth:`Experiment.section`);
- every claim of the paper its numbers check (:meth:`Experiment.claims`), judged at every
  training budget (:func:`judged`), or not run with the reason, so that no report hides one.

The built-in experiments are the modules of this package: each registers its experiment when it
is imported, and :func:`experiments` imports them all, so a new table is one new module. The
order of :attr:`Experiment.order` is the order ``reproduce`` runs them in: an experiment whose
runs others reuse comes first, so those runs carry its names in the plan.
"""

from __future__ import annotations

import importlib
import pkgutil
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from msdpn_core.errors import MsdpnError
from msdpn_data.handle import DatasetHandle

from msdpn_bench.config import RunConfig
from msdpn_bench.experiments.plan import Measured, Plan
from msdpn_bench.experiments.runner import Echo, Runner
from msdpn_bench.protocols import Protocol, protocol_for
from msdpn_bench.report.claims import Claim, held_against, not_run, over_budgets
from msdpn_bench.report.curves import CurvePoint, write_curves
from msdpn_bench.report.spreads import measured_spread


class ExperimentError(MsdpnError, ValueError):
    """An unknown experiment, or one registered twice."""


@dataclass(frozen=True)
class Context:
    """What an experiment runs in: the base configuration, the runner that trains, evaluates and
    writes (with its dataset, seeds and budgets), and the dataset's protocol.

    Attributes:
        retrain: the scan study trains one model per point instead of evaluating one model at
            every point (:mod:`~msdpn_bench.experiments.sweep`).
        init_from: the checkpoint each ``(model, input method)`` starts from instead of ImageNet
            or scratch (the paper's NCLT runs start from its KITTI model).
    """

    base: RunConfig
    runner: Runner
    protocol: Protocol
    retrain: bool = False
    init_from: Mapping[tuple[str, str], Path] | None = None

    @property
    def dataset(self) -> DatasetHandle:
        """The dataset every run trains on (and is evaluated on, without a test dataset): the runner's."""
        return self.runner.dataset

    @property
    def test_dataset(self) -> DatasetHandle:
        """The dataset every run is evaluated on: the runner's test dataset, else :attr:`dataset`."""
        return self.runner.eval_dataset

    def start_of(self, model: str, input_method: str) -> Path | None:
        """The checkpoint a run of ``model`` with ``input_method`` starts from, if any."""
        return (self.init_from or {}).get((model, input_method))


@dataclass(frozen=True)
class Outcome:
    """What an experiment made: ``value`` (its table, points or results, for its claims and its
    section), the names of the files it wrote into the output folder, and its measurements."""

    value: Any
    files: tuple[str, ...] = ()
    measured: tuple[Measured, ...] = ()


class Experiment(ABC):
    """One table or figure (see the module docstring)."""

    #: A short id, e.g. ``"csfa"``.
    name: str
    #: What the paper calls it, e.g. ``"Table II"`` (:meth:`title` may depend on the protocol).
    label: str = ""
    #: The protocols it applies on.
    protocols: tuple[str, ...]
    #: Where ``reproduce`` runs it, lowest first.
    order: int = 100
    #: The stem of its files (its learning curves are ``<stem>-curves.*`` in ``reproduce``).
    stem: str = ""

    def title(self, protocol: Protocol) -> str:
        """What the paper calls it on ``protocol``, e.g. ``"Table II"``."""
        return self.label or self.name

    def applies(self, ctx: Context) -> bool:
        """Whether it can run on this dataset (e.g. the resolution study needs a laser finer
        than the resolutions it decimates to)."""
        return ctx.protocol.name in self.protocols

    def why_not(self, ctx: Context) -> str:
        """Why it does not run on this dataset (when :meth:`applies` is false)."""
        return f"{self.title(ctx.protocol)} runs on the {'/'.join(self.protocols)} protocol, not {ctx.protocol.name}"

    @abstractmethod
    def plan(self, ctx: Context) -> Plan:
        """The runs and evaluations it needs."""

    @abstractmethod
    def value(self, ctx: Context, measured: Sequence[Measured]) -> Any:
        """Its rows (or points, or results) from the measurements, in the order of the plan's
        evaluations; no file is written."""

    @abstractmethod
    def write(self, ctx: Context, measured: Sequence[Measured], value: Any) -> tuple[str, ...]:
        """Write its files (through :mod:`msdpn_bench.report`); returns their names."""

    def claims(self, ctx: Context, value: Any) -> list[Claim]:
        """Every claim of the paper it checks, judged on ``value`` (``None``: not run, each claim
        then says why)."""
        return []

    def section(self, ctx: Context, value: Any) -> str:
        """Its section of ``report.md`` (Markdown, starting with a ``##`` heading)."""
        return f"## {self.title(ctx.protocol)}\n"


_REGISTRY: dict[str, Experiment] = {}
_discovered = False


def register(experiment: Experiment) -> Experiment:
    """Add ``experiment`` to the registry (a name may be registered once); returns it."""
    if experiment.name in _REGISTRY:
        raise ExperimentError(f"experiment {experiment.name!r} is registered twice")
    _REGISTRY[experiment.name] = experiment
    return experiment


def unregister(name: str) -> None:
    """Remove experiment ``name`` from the registry."""
    _REGISTRY.pop(name, None)


def _discover() -> None:
    """Import every module of this package once: the built-in experiments register themselves."""
    global _discovered
    if not _discovered:
        _discovered = True
        package = importlib.import_module(__package__)
        for module in pkgutil.iter_modules(package.__path__):
            importlib.import_module(f"{__package__}.{module.name}")


def experiments(protocol: str | None = None) -> list[Experiment]:
    """Every registered experiment (those of ``protocol``, if given), in :attr:`~Experiment.order`."""
    _discover()
    found = [e for e in _REGISTRY.values() if protocol is None or protocol in e.protocols]
    return sorted(found, key=lambda e: (e.order, e.name))


def get(name: str) -> Experiment:
    """The registered experiment ``name``."""
    _discover()
    if name not in _REGISTRY:
        raise ExperimentError(f"unknown experiment {name!r}; known: {', '.join(e.name for e in experiments())}")
    return _REGISTRY[name]


def context(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, cache: str | Path | None = None,
            retrain: bool = False, progress: bool = True, echo: Echo = print, device: str = "auto", seeds: int = 1,
            budgets: Sequence[float] = (), init_from: Mapping[tuple[str, str], Path] | None = None,
            metrics: Sequence[str] = (), test_dataset: DatasetHandle | None = None) -> Context:
    """The context of an experiment writing into ``out`` with its runs in ``cache``, each row
    trained with ``seeds`` seeds and evaluated at ``budgets`` with the metric groups of the
    dataset's protocol and ``metrics``, on ``test_dataset`` if given
    (:class:`~msdpn_bench.experiments.runner.Runner`)."""
    protocol = protocol_for(dataset.name)
    runner = Runner(dataset, out, cache=cache, progress=progress, echo=echo, device=device, seeds=seeds,
                    budgets=budgets, metrics=(*protocol.metrics, *metrics), test_dataset=test_dataset)
    return Context(base, runner, protocol, retrain, init_from)


def run(experiment: Experiment, ctx: Context, *, curves_prefix: str = "") -> Outcome:
    """Plan, train or reuse, evaluate, write: one experiment, start to end; with budgets, its
    learning curves too (``<curves_prefix>curves.*``)."""
    measured = ctx.runner.measure(experiment.plan(ctx))
    value = experiment.value(ctx, measured)
    files = experiment.write(ctx, measured, value)
    if ctx.runner.budgets:
        title = f"{ctx.dataset.name}: {experiment.title(ctx.protocol)}, RMSE by training samples"
        files += write_curves(curve_points(measured), ctx.runner.out, curves_prefix, title)
    return Outcome(value, files, tuple(measured))


def judged(experiment: Experiment, ctx: Context, outcome: Outcome | None) -> list[Claim]:
    """Every claim ``experiment`` checks: judged on ``outcome`` at every budget
    (:func:`~msdpn_bench.report.claims.over_budgets`), a one-seed claim held against the seed
    spread measured for the dataset, preset and budget
    (:func:`~msdpn_bench.report.spreads.measured_spread`), or not run, saying why."""
    if outcome is None:
        why = experiment.why_not(ctx)
        return [not_run(c.source, c.text, why) for c in experiment.claims(ctx, None)]
    budgets = outcome.measured[0].budgets if outcome.measured else [None]

    def at(budget: float | None) -> list[Claim]:  # one seed: held against the spread measured there
        value = outcome.value if budget is None else experiment.value(ctx, [m.at(budget) for m in outcome.measured])
        spread = measured_spread(ctx.dataset.name, ctx.base.preset, budget)
        return [held_against(claim, spread) for claim in experiment.claims(ctx, value)]

    if budgets == [None]:
        return at(None)
    return over_budgets({b: at(b) for b in budgets})


def curve_points(measured: Sequence[Measured]) -> list[CurvePoint]:
    """Every evaluation at every budget, its seeds averaged: the points of the learning curves."""
    points = []
    for m in measured:
        for budget in m.budgets:
            mine = [p for p in m.points if p.budget == budget]
            points.append(CurvePoint(m.evaluation.name, budget, mine[0].steps, mine[0].samples,
                                     sum(p.train_s for p in mine) / len(mine), m.at(budget).result.overall))
    return points


def dry_run(experiment: Experiment, ctx: Context) -> list[dict[str, Any]]:
    """The ``--dry-run`` entries of ``experiment``: one per run (nothing runs)."""
    return ctx.runner.plan_entries(experiment.plan(ctx))
