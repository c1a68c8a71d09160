"""The paper's ablation studies: rows of msdpn variants (Table I: :mod:`~msdpn_bench.experiments.loss`,
Table II: :mod:`~msdpn_bench.experiments.csfa`).

Every row is one msdpn training run, a variant of the base configuration (preset, file,
``--set`` overrides): the variant's builder arguments are laid over ``model_args.msdpn`` and it
may set the loss. Runs share the cache of ``compare``, keyed by their training settings:
Table I's "L_r, ref-d" row and Table II's "2xRes-18, connection + conv" row are one run,
trained once. Tables go to ``<out>/ablation-<table>.{md,csv,tex,json}``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from msdpn_core.errors import MsdpnError
from msdpn_core.inputs import LASER_INPUT_METHODS
from msdpn_data.handle import DatasetHandle

from msdpn_bench.config import RunConfig
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.plan import Measured, Plan, flagged_note, seeds_note
from msdpn_bench.experiments.registry import Context
from msdpn_bench.experiments.runner import Echo
from msdpn_bench.paper import PaperRow
from msdpn_bench.report.beside import beside_the_paper
from msdpn_bench.report.claims import Claim
from msdpn_bench.report.tables import (
    LOSS_LABELS,
    AblationTable,
    ResultRow,
    table_files,
    write_table,
)
from msdpn_bench.run_models import card

MODEL = "msdpn"


class AblationError(MsdpnError, ValueError):
    """An unknown table, row or input method."""


@dataclass(frozen=True)
class Variant:
    """One row of an ablation table.

    Attributes:
        name: a short id, e.g. ``"liao-proj-d"`` or ``"2-conv"`` (``--rows`` picks by it).
        input_method: ``"proj-d"`` or ``"ref-d"``.
        model_args: laid over the base configuration's ``model_args.msdpn``.
        loss: ``"l1"`` (L_r) or ``"liao"`` (L_r + L_c).
    """

    name: str
    input_method: str
    model_args: dict[str, Any] = field(default_factory=dict)
    loss: str = "l1"

    @property
    def stages(self) -> int:
        """N, the number of stacked ResNet-18 U-Nets."""
        return int(self.model_args.get("stages", 2))

    @property
    def csfa(self) -> str:
        """``"none"``, ``"connection"`` or ``"conv"``; a single stage has no CSFA."""
        return "none" if self.stages == 1 else str(self.model_args.get("csfa", "conv"))

    def config(self, base: RunConfig) -> RunConfig:
        """``base`` with this variant's msdpn arguments, loss and input method.

        Arguments equal to msdpn's defaults are left out, so that the run's cache key is the
        one ``compare`` gives the same model (e.g. Table II's "1" is the quick preset's msdpn).
        """
        args = {**base.model_args_for(MODEL), **self.model_args}
        defaults = card(MODEL).defaults
        own = {k: v for k, v in args.items() if k not in defaults or defaults[k] != v}
        return base.replace(model=MODEL, input_method=self.input_method,
                            loss=dataclasses.replace(base.loss, kind=self.loss),
                            model_args={**base.model_args, MODEL: own})

    def info(self) -> dict[str, Any]:
        """What the table's label cells and the JSON say of the row."""
        return {"row": self.name, "loss": self.loss, "stages": self.stages, "csfa": self.csfa}


@dataclass(frozen=True, kw_only=True)
class Ablation(registry.Experiment):
    """A table of msdpn variants, written as ``ablation-<name>.*``.

    Attributes:
        name: the experiment's id (``--table``).
        label: what the paper calls it.
        order: where ``reproduce`` runs it.
        varies: what the caption says the table varies (``{input_method}``: the rows' input).
        variants_for: the rows, in the paper's order, for the chosen input methods (``None``: the
            table's own).
        claims_of: the paper's claims, checked on the written table (``None`` when it was not run).
        paper: the paper's numbers, by ``paper_key`` of a row of ours.
        input_methods: the chosen input methods (``--input-methods``).
        rows: only the variants of these names (``--rows``).
    """

    name: str
    label: str
    order: int
    varies: str
    variants_for: Callable[[Sequence[str] | None], list[Variant]]
    claims_of: Callable[[AblationTable | None], list[Claim]]
    paper: Mapping[Any, PaperRow]
    paper_key: Callable[[ResultRow], Any] = lambda row: row.info["row"]
    input_methods: Sequence[str] | None = None
    rows: Sequence[str] | None = None
    protocols: tuple[str, ...] = ("indoor",)

    def __post_init__(self) -> None:
        for method in self.input_methods or ():
            if method not in LASER_INPUT_METHODS:
                raise AblationError(f"input method {method!r}: the ablations compare proj-d and ref-d")
        self.chosen()  # unknown rows fail before any data is read

    def choose(self, input_methods: Sequence[str] | None = None, rows: Sequence[str] | None = None) -> Ablation:
        """This table with other input methods and only some rows."""
        return dataclasses.replace(self, input_methods=input_methods, rows=rows)

    def chosen(self) -> list[Variant]:
        """The variants of the chosen input methods, only those named in ``rows`` if given."""
        found = self.variants_for(self.input_methods)
        if self.rows:
            names = [v.name for v in found]
            unknown = [r for r in self.rows if r not in names]
            if unknown:
                raise AblationError(f"--table {self.name}: unknown row(s) {', '.join(unknown)}; "
                                    f"rows: {', '.join(names)}")
            found = [v for v in found if v.name in self.rows]
        return found

    @property
    def stem(self) -> str:
        return f"ablation-{self.name}"

    def plan(self, ctx: Context) -> Plan:
        return Plan.each_once([(v.name, ctx.runner.plan_run(v.config(ctx.base))) for v in self.chosen()])

    def value(self, ctx: Context, measured: Sequence[Measured]) -> AblationTable:
        chosen = self.chosen()
        h, w = ctx.base.size
        caption = (f"Ablation, {self.varies.format(input_method=chosen[0].input_method)}: {ctx.dataset.name} "
                   f"({measured[0].result.split} split{flagged_note(measured)}), preset {ctx.base.preset}, "
                   f"input {h}x{w}{seeds_note(measured)}; RMSE in {measured[0].result.units}, deltas in %, "
                   f"FLOPs = multiply-accumulates at {h}x{w}")
        return AblationTable(self.name, [_row(v, m) for v, m in zip(chosen, measured, strict=True)], caption)

    def write(self, ctx: Context, measured: Sequence[Measured], value: AblationTable) -> tuple[str, ...]:
        write_table(value, ctx.runner.out, self.stem)
        ctx.runner.write_log(f"{self.stem}-runs.json",
                             [m.log(**v.info()) for v, m in zip(self.chosen(), measured, strict=True)])
        return table_files(self.stem)

    def claims(self, ctx: Context, value: AblationTable | None) -> list[Claim]:
        return self.claims_of(value)

    def section(self, ctx: Context, value: AblationTable) -> str:
        return "\n".join([f"## {self.title(ctx.protocol)}", "", value.to_markdown(),
                          beside_the_paper(value, self.paper, self.paper_key, ctx.dataset.depth_units, "mm")])


def ablation_for(table: str, input_methods: Sequence[str] | None = None,
                 rows: Sequence[str] | None = None) -> Ablation:
    """The registered ablation called ``table`` (``"loss"``: Table I, ``"csfa"``: Table II), with
    these input methods and rows."""
    found = [e for e in registry.experiments() if isinstance(e, Ablation)]
    for ablation in found:
        if ablation.name == table:
            return ablation.choose(input_methods, rows)
    raise AblationError(f"unknown ablation table {table!r}; use one of {', '.join(a.name for a in found)}")


def variants(table: str, input_methods: Sequence[str] | None = None,
             rows: Sequence[str] | None = None) -> list[Variant]:
    """The rows of ``table`` (``"loss"`` or ``"csfa"``), optionally only those named in ``rows``."""
    return ablation_for(table, input_methods, rows).chosen()


def outputs(table: str) -> tuple[str, ...]:
    """The files :func:`ablation` writes for ``table``."""
    return table_files(f"ablation-{table}")


def ablation(base: RunConfig, dataset: DatasetHandle, table: str, out: str | Path, *,
             input_methods: Sequence[str] | None = None, rows: Sequence[str] | None = None,
             cache: str | Path | None = None, progress: bool = True, echo: Echo = print, seeds: int = 1,
             budgets: Sequence[float] = ()) -> AblationTable:
    """Train (or reuse) every row of ``table``, evaluate each, write and return the table.

    Args:
        base: the configuration (preset + file + overrides) every row starts from.
        dataset: the dataset (:func:`msdpn_data.catalog.open_dataset`).
        table: ``"loss"`` (Table I) or ``"csfa"`` (Table II).
        out: the folder for the table files.
        input_methods: Table I's input methods (default proj-d, ref-d); Table II's one method
            (default ref-d, the input of the paper's final model).
        rows: only these rows (see :func:`variants`).
        cache: where runs live (default ``<out>/runs``); share it with ``compare`` to reuse.
        progress: progress bars.
        echo: where the one-line progress reports go.
        seeds: seeds per row (the table shows their mean ± std).
        budgets: training budgets (learning curves, ``curves.*``).
    """
    experiment = ablation_for(table, input_methods, rows)
    ctx = registry.context(base, dataset, out, cache=cache, progress=progress, echo=echo, seeds=seeds,
                           budgets=budgets)
    return registry.run(experiment, ctx).value


def _row(variant: Variant, m: Measured) -> ResultRow:
    cfg = m.run.config
    info = {**variant.info(), "model_args": cfg.builder_args, "split": m.result.split,
            "folder": str(m.run.folder), **m.timing}
    label = f"{MODEL} (N={variant.stages}, CSFA {variant.csfa}, {LOSS_LABELS[variant.loss]})"
    return ResultRow(variant.input_method, label, f"{variant.stages}xRes-18", m.profile.params, m.profile.macs,
                     cfg.size, m.result.overall, info)
