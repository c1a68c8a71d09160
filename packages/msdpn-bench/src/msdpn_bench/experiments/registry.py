"""The experiment registry: every table and figure that ``msdpn-bench reproduce`` makes.

An experiment is an :class:`Experiment` registered with :func:`register`. It says

- on which protocols it applies (:mod:`msdpn_bench.protocols`: ``"indoor"``, ``"kitti"``,
  ``"nclt"``) and what it is called there (``"Table III"``, ``"Table IV"``);
- which runs and evaluations it needs (:meth:`Experiment.plan`, a
  :class:`~msdpn_bench.experiments.core.Plan`), which the
  :class:`~msdpn_bench.experiments.core.Runner` trains or reuses and evaluates;
- how the measurements become its rows and files (:meth:`Experiment.write`, through
  :mod:`msdpn_bench.report`), and its section of ``report.md`` (:meth:`Experiment.section`);
- which of the paper's claims its numbers check (:meth:`Experiment.claims`).

The built-in experiments are the modules of this package: each registers its experiment when it
is imported, and :func:`experiments` imports them all, so a new table is one new module. The
order of :attr:`Experiment.order` is the order ``reproduce`` runs them in: an experiment whose
runs others reuse comes first, so those runs carry its names in the plan.
"""

from __future__ import annotations

import importlib
import pkgutil
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from msdpn_core.errors import MsdpnError
from msdpn_data.handle import DatasetHandle

from msdpn_bench.config import RunConfig
from msdpn_bench.experiments.core import Echo, Measured, Plan, Runner
from msdpn_bench.protocols import Protocol, protocol_for
from msdpn_bench.report.claims import Claim


class ExperimentError(MsdpnError, ValueError):
    """An unknown experiment, or one registered twice."""


@dataclass(frozen=True)
class Context:
    """What an experiment runs in: the base configuration, the dataset, its protocol, and the
    runner that trains, evaluates and writes.

    Attributes:
        retrain: the scan study trains one model per point instead of evaluating one model at
            every point (:mod:`~msdpn_bench.experiments.sweep`).
    """

    base: RunConfig
    dataset: DatasetHandle
    runner: Runner
    retrain: bool = False

    @property
    def protocol(self) -> Protocol:
        return protocol_for(self.dataset.name)


@dataclass(frozen=True)
class Outcome:
    """What an experiment made: ``value`` (its table, points or results, for its claims and its
    section) and the names of the files it wrote into the output folder."""

    value: Any
    files: tuple[str, ...] = field(default_factory=tuple)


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

    def title(self, protocol: Protocol) -> str:
        """What the paper calls it on ``protocol``, e.g. ``"Table II"``."""
        return self.label or self.name

    def applies(self, ctx: Context) -> bool:
        """Whether it can run on this dataset (e.g. the resolution study needs a laser finer
        than the resolutions it decimates to)."""
        return ctx.protocol.name in self.protocols

    @abstractmethod
    def plan(self, ctx: Context) -> Plan:
        """The runs and evaluations it needs."""

    @abstractmethod
    def write(self, ctx: Context, measured: Sequence[Measured]) -> Outcome:
        """Turn the measurements (in the order of the plan's evaluations) into its files."""

    def claims(self, ctx: Context, outcome: Outcome) -> list[Claim]:
        """The claims of the paper its numbers check."""
        return []

    def section(self, ctx: Context, outcome: Outcome) -> str:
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
            retrain: bool = False, progress: bool = True, echo: Echo = print, device: str = "auto") -> Context:
    """The context of an experiment writing into ``out`` with its runs in ``cache``."""
    runner = Runner(dataset, out, cache=cache, progress=progress, echo=echo, device=device)
    return Context(base, dataset, runner, retrain)


def run(experiment: Experiment, ctx: Context) -> Outcome:
    """Plan, train or reuse, evaluate, write: one experiment, start to end."""
    return experiment.write(ctx, ctx.runner.measure(experiment.plan(ctx)))


def dry_run(experiment: Experiment, ctx: Context) -> list[dict[str, Any]]:
    """The ``--dry-run`` entries of ``experiment``: one per run (nothing runs)."""
    return ctx.runner.plan_entries(experiment.plan(ctx))
