"""Table III: every model x input method on one dataset, with params and FLOPs.

The table goes to ``<out>/comparison.{md,csv,tex,json}`` and the runs' timings to
``<out>/runs.json``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from msdpn_data.datasets import DatasetHandle

from msdpn_bench.config import RunConfig
from msdpn_bench.experiments.core import Echo, Experiment, Measured
from msdpn_bench.models import describe
from msdpn_bench.report.tables import ComparisonTable, ResultRow, table_files, write_table

STEM = "comparison"
#: The files :func:`compare` writes into its output folder.
OUTPUTS = table_files(STEM)


def compare(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, models: Sequence[str] | None = None,
            input_methods: Sequence[str] | None = None, cache: str | Path | None = None,
            progress: bool = True, echo: Echo = print, prepare_s: float = 0.0) -> ComparisonTable:
    """Train or reuse every combination, evaluate each, write and return the table.

    Args:
        base: the configuration (preset + file + overrides); ``compare.models`` and
            ``compare.input_methods`` are the defaults of ``models`` and ``input_methods``.
        dataset: the dataset (:func:`msdpn_data.datasets.open_dataset`).
        out: the folder for the table files.
        cache: where runs live (default ``<out>/runs``); share it between comparisons to reuse.
        prepare_s: seconds spent preparing the dataset (generating synthetic data), for the log.
    """
    exp = Experiment(dataset, out, cache=cache, progress=progress, echo=echo)
    runs = exp.plan_grid(base, models or base.compare.models, input_methods or base.compare.input_methods)
    measured = exp.measure(runs, [f"{r.model} {r.input_method}" for r in runs])
    h, w = base.size
    split = measured[0].result.split if measured else base.data.eval_split
    caption = (f"{dataset.name} ({split} split), preset {base.preset}, input {h}x{w}; "
               f"FLOPs = multiply-accumulates at {h}x{w}")
    table = ComparisonTable([_row(m) for m in measured], caption)
    write_table(table, exp.out, STEM)
    exp.write_log("runs.json", [m.log() for m in measured], prepare_s=round(prepare_s, 1))
    return table


def _row(m: Measured) -> ResultRow:
    cfg = m.run.config
    return ResultRow(m.run.input_method, describe(m.run.model, cfg.builder_args), m.profile.backbone,
                     m.profile.params, m.profile.macs, cfg.size, m.result.overall,
                     {"split": m.result.split, "folder": str(m.run.folder), **m.timing})

