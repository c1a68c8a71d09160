"""The paper's ablation studies: Table I (loss x input method) and Table II (stages x CSFA).

Every row is one msdpn training run, a variant of the base configuration (preset, file,
``--set`` overrides): the variant's builder arguments are laid over ``model_args.msdpn`` and it
may set the loss. Runs share the cache of ``compare``, keyed by their training settings:
Table I's "L_r, ref-d" row and Table II's "2xRes-18, connection + conv" row are one run,
trained once. Tables go to ``<out>/ablation-<table>.{md,csv,tex,json}``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from msdpn_core.errors import MsdpnError
from msdpn_core.inputs import LASER_INPUT_METHODS
from msdpn_data.datasets import DatasetHandle

from msdpn_bench.config import RunConfig
from msdpn_bench.experiments.core import Echo, Experiment, Measured
from msdpn_bench.models import card
from msdpn_bench.report.tables import (
    LOSS_LABELS,
    AblationTable,
    ResultRow,
    table_files,
    write_table,
)

MODEL = "msdpn"
TABLES = ("loss", "csfa")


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


def loss_variants(input_methods: Sequence[str] = LASER_INPUT_METHODS) -> list[Variant]:
    """Table I: L_r + L_c (a bin head, Liao's loss) and L_r alone, x input method; N = 2.

    The L_r rows have the same arguments as Table II's 2xRes-18 conv row, so they share one
    cached run.
    """
    rows = []
    for loss, head in (("liao", "bins"), ("l1", "regression")):
        for method in input_methods:
            rows.append(Variant(f"{loss}-{method}", method, {"stages": 2, "csfa": "conv", "head": head}, loss))
    return rows


def csfa_variants(input_method: str = "ref-d") -> list[Variant]:
    """Table II: 1xRes-18; 2xRes-18 without CSFA, with the connection, with connection + conv;
    4xRes-18 with connection + conv. L_r, regression head."""
    shapes = ((1, "conv"), (2, "none"), (2, "connection"), (2, "conv"), (4, "conv"))
    return [Variant(f"{n}-{c}" if n > 1 else "1", input_method,
                    {"stages": n, "head": "regression"} | ({"csfa": c} if n > 1 else {}))
            for n, c in shapes]


def variants(table: str, input_methods: Sequence[str] | None = None,
             rows: Sequence[str] | None = None) -> list[Variant]:
    """The rows of ``table`` (``"loss"`` or ``"csfa"``), optionally only those named in ``rows``.

    ``input_methods``: Table I's input methods (default proj-d, ref-d); Table II's one method
    (default ref-d, the input of the paper's final model).
    """
    for method in input_methods or ():
        if method not in LASER_INPUT_METHODS:
            raise AblationError(f"input method {method!r}: the ablations compare proj-d and ref-d")
    if table == "loss":
        found = loss_variants(tuple(input_methods or LASER_INPUT_METHODS))
    elif table == "csfa":
        if input_methods and len(input_methods) != 1:
            raise AblationError("--table csfa takes one input method (the paper's: ref-d)")
        found = csfa_variants(input_methods[0] if input_methods else "ref-d")
    else:
        raise AblationError(f"unknown ablation table {table!r}; use one of {', '.join(TABLES)}")
    if rows:
        names = [v.name for v in found]
        unknown = [r for r in rows if r not in names]
        if unknown:
            raise AblationError(f"--table {table}: unknown row(s) {', '.join(unknown)}; rows: {', '.join(names)}")
        found = [v for v in found if v.name in rows]
    return found


def outputs(table: str) -> tuple[str, ...]:
    """The files :func:`ablation` writes for ``table``."""
    return table_files(f"ablation-{table}")


def ablation(base: RunConfig, dataset: DatasetHandle, table: str, out: str | Path, *,
             input_methods: Sequence[str] | None = None, rows: Sequence[str] | None = None,
             cache: str | Path | None = None, progress: bool = True, echo: Echo = print) -> AblationTable:
    """Train (or reuse) every row of ``table``, evaluate each, write and return the table.

    Args:
        base: the configuration (preset + file + overrides) every row starts from.
        dataset: the dataset (:func:`msdpn_data.datasets.open_dataset`).
        table: ``"loss"`` (Table I) or ``"csfa"`` (Table II).
        out: the folder for the table files.
        input_methods: see :func:`variants`.
        rows: only these rows (see :func:`variants`).
        cache: where runs live (default ``<out>/runs``); share it with ``compare`` to reuse.
    """
    chosen = variants(table, input_methods, rows)
    exp = Experiment(dataset, out, cache=cache, progress=progress, echo=echo)
    measured = exp.measure([exp.plan(v.config(base)) for v in chosen], [v.name for v in chosen])
    h, w = base.size
    what = "loss x input method (N=2)" if table == "loss" else f"stages x CSFA ({chosen[0].input_method})"
    caption = (f"Ablation, {what}: {dataset.name} ({measured[0].result.split} split), preset {base.preset}, "
               f"input {h}x{w}; RMSE in {measured[0].result.units}, deltas in %, "
               f"FLOPs = multiply-accumulates at {h}x{w}")
    result = AblationTable(table, [_row(v, m) for v, m in zip(chosen, measured, strict=True)], caption)
    write_table(result, exp.out, f"ablation-{table}")
    exp.write_log(f"ablation-{table}-runs.json", [m.log(**v.info()) for v, m in zip(chosen, measured, strict=True)])
    return result


def dry_run(base: RunConfig, dataset: DatasetHandle, table: str, out: str | Path, *,
            input_methods: Sequence[str] | None = None, rows: Sequence[str] | None = None,
            cache: str | Path | None = None) -> list[dict]:
    """The plan of :func:`ablation`, one entry per row's run; nothing runs."""
    exp = Experiment(dataset, out, cache=cache)
    return [exp.plan_entry(exp.plan(v.config(base)), v.name) for v in variants(table, input_methods, rows)]


def _row(variant: Variant, m: Measured) -> ResultRow:
    cfg = m.run.config
    info = {**variant.info(), "model_args": cfg.builder_args, "split": m.result.split,
            "folder": str(m.run.folder), **m.timing}
    label = f"{MODEL} (N={variant.stages}, CSFA {variant.csfa}, {LOSS_LABELS[variant.loss]})"
    return ResultRow(variant.input_method, label, f"{variant.stages}xRes-18", m.profile.params, m.profile.macs,
                     cfg.size, m.result.overall, info)
