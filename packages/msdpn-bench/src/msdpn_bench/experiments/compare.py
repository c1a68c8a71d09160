"""Table III (Table IV on KITTI): every model x input method on one dataset, with params and FLOPs.

The table goes to ``<out>/comparison.{md,csv,tex,json}``, a qualitative comparison like the
paper's Figs. 8 and 9 to ``<out>/comparison.png`` and the runs' timings to ``<out>/runs.json``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from msdpn_data.colour import colourise_depth, depth_range
from msdpn_data.datasets import DatasetHandle

from msdpn_bench import data as bench_data
from msdpn_bench.checkpoint import load_checkpoint
from msdpn_bench.config import RunConfig
from msdpn_bench.evaluate import depth_range_of, model_from_checkpoint
from msdpn_bench.experiments.core import Echo, Experiment, Measured, Run
from msdpn_bench.models import describe
from msdpn_bench.predict import Predictor, predict_depth
from msdpn_bench.report.plots import comparison_grid, scan_overlay, write_rgb_png
from msdpn_bench.report.tables import (
    LOSS_LABELS,
    ComparisonTable,
    ResultRow,
    table_files,
    write_table,
)

STEM = "comparison"
#: The qualitative comparison, like the paper's Figs. 8 and 9.
PICTURE = "comparison.png"
#: The files :func:`compare` writes into its output folder.
OUTPUTS = (*table_files(STEM), PICTURE)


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
    runs = plan(exp, base, models, input_methods)
    measured = exp.measure(runs, [f"{r.model} {r.input_method}" for r in runs])
    h, w = base.size
    split = measured[0].result.split if measured else base.data.eval_split
    caption = (f"{dataset.name} ({split} split), preset {base.preset}, input {h}x{w}; "
               f"{losses_caption(measured)}; FLOPs = multiply-accumulates at {h}x{w}")
    table = ComparisonTable([_row(m) for m in measured], caption)
    write_table(table, exp.out, STEM)
    if measured:
        write_rgb_png(exp.path(PICTURE), qualitative(dataset, measured))
    exp.write_log("runs.json", [m.log() for m in measured], prepare_s=round(prepare_s, 1))
    return table


def plan(exp: Experiment, base: RunConfig, models: Sequence[str] | None = None,
         input_methods: Sequence[str] | None = None) -> list[Run]:
    """The table's runs: every model x input method (default: the configuration's lists)."""
    return exp.plan_grid(base, models or base.compare.models, input_methods or base.compare.input_methods)


def dry_run(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, models: Sequence[str] | None = None,
            input_methods: Sequence[str] | None = None, cache: str | Path | None = None) -> list[dict]:
    """The plan of :func:`compare`, one entry per run (:meth:`Experiment.plan_entry`); nothing runs."""
    exp = Experiment(dataset, out, cache=cache)
    return [exp.plan_entry(r, f"{r.model} {r.input_method}") for r in plan(exp, base, models, input_methods)]


def qualitative(dataset: DatasetHandle, measured: Sequence[Measured], frames: int = 3) -> np.ndarray:
    """The paper's qualitative comparison (Figs. 8 and 9) for a few test frames, evenly spread
    over the split: RGB with the scan over it, the ground truth and every row's prediction, on
    one colour scale per frame (the ground truth's)."""
    runs = [m.run for m in measured]
    first = bench_data.view(runs[0].config, dataset, runs[0].config.data.eval_split, train=False)
    picks = np.unique(np.linspace(0, len(first) - 1, min(frames, len(first))).round().astype(int))
    predictions = []
    for run in runs:
        ckpt = load_checkpoint(run.checkpoint)
        predictor = Predictor(model_from_checkpoint(ckpt, run.checkpoint).eval(), run.config, str(run.checkpoint),
                              depth_range_of(ckpt, dataset.depth_range))
        view = bench_data.view(run.config, dataset, run.config.data.eval_split, train=False)
        predictions.append([predict_depth(predictor, view[int(i)]) for i in picks])
    rows = []
    for k, i in enumerate(picks):
        sample = first[int(i)]
        rgb = np.ascontiguousarray(sample["rgb"].numpy().transpose(1, 2, 0))  # (H, W, 3) uint8
        gt = sample["gt"][0].numpy()
        lo, hi = depth_range(gt, predictions[0][k])
        rows.append([scan_overlay(rgb, sample["proj_d"][0].numpy(), lo, hi), colourise_depth(gt, lo, hi),
                     *(colourise_depth(p[k], lo, hi) for p in predictions)])
    titles = ["RGB + scan", "Ground truth", *(f"{r.model} {r.input_method}" for r in runs)]
    return comparison_grid(rows, titles)


def losses_caption(measured: Sequence[Measured]) -> str:
    """Which loss each model trained with, e.g. ``"loss: L_r + L_c for liao, L_r for the others"``."""
    kinds: dict[str, list[str]] = {}
    for m in measured:
        models = kinds.setdefault(m.run.config.loss_kind, [])
        if m.run.model not in models:
            models.append(m.run.model)
    if len(kinds) == 1:
        return f"loss: {LOSS_LABELS[next(iter(kinds))]}"
    common = "l1" if "l1" in kinds else max(kinds, key=lambda k: len(kinds[k]))  # L_r: the usual
    parts = [f"{LOSS_LABELS[k]} for {', '.join(names)}" for k, names in kinds.items() if k != common]
    return f"loss: {', '.join(parts)}, {LOSS_LABELS[common]} for the others"


def _row(m: Measured) -> ResultRow:
    cfg = m.run.config
    return ResultRow(m.run.input_method, describe(m.run.model, cfg.builder_args), m.profile.backbone,
                     m.profile.params, m.profile.macs, cfg.size, m.result.overall,
                     {"model": m.run.model, "split": m.result.split, "loss": cfg.loss_kind,
                      "folder": str(m.run.folder), **m.timing})

