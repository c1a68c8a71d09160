"""Table III (Table IV on KITTI): every model x input method on one dataset, with params and FLOPs.

The table goes to ``<out>/comparison.{md,csv,tex,json}``, a qualitative comparison like the
paper's Figs. 8 and 9 to ``<out>/comparison.png`` and the runs' timings to ``<out>/runs.json``.
On NCLT the same runs are the comparison behind Fig. 6 (:mod:`~msdpn_bench.experiments.dates`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from msdpn_data.colour import colourise_depth, depth_range
from msdpn_data.handle import DatasetHandle

from msdpn_bench import data as bench_data
from msdpn_bench import paper
from msdpn_bench.checkpoint import load_checkpoint
from msdpn_bench.config import RunConfig
from msdpn_bench.evaluate import depth_range_of, model_from_checkpoint
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.core import Echo, Measured, Plan
from msdpn_bench.experiments.registry import Context, Outcome
from msdpn_bench.models import describe
from msdpn_bench.predict import Predictor, predict_depth
from msdpn_bench.protocols import Protocol
from msdpn_bench.report.beside import beside_the_paper
from msdpn_bench.report.claims import AGREES, DISAGREES, Claim, beats, row_metrics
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
#: The paper's table on each protocol, with its numbers.
PAPER_TABLES = {"indoor": ("Table III", paper.TABLE_III), "kitti": ("Table IV", paper.TABLE_IV)}


class Comparison(registry.Experiment):
    """Every model x input method (default: the configuration's ``compare`` lists)."""

    name = "compare"
    protocols = ("indoor", "kitti", "nclt")
    order = 10

    def __init__(self, models: Sequence[str] | None = None, input_methods: Sequence[str] | None = None,
                 prepare_s: float = 0.0) -> None:
        self.models, self.input_methods, self.prepare_s = models, input_methods, prepare_s

    def title(self, protocol: Protocol) -> str:
        return PAPER_TABLES[protocol.name][0] if protocol.name in PAPER_TABLES else "the comparison (Fig. 6's runs)"

    def plan(self, ctx: Context) -> Plan:
        base = ctx.base
        runs = [ctx.runner.plan(base.for_run(m, method)) for m in self.models or base.compare.models
                for method in self.input_methods or base.compare.input_methods]
        return Plan.each_once([(f"{r.model} {r.input_method}", r) for r in runs])

    def write(self, ctx: Context, measured: Sequence[Measured]) -> Outcome:
        runner, base = ctx.runner, ctx.base
        h, w = base.size
        split = measured[0].result.split if measured else base.data.eval_split
        caption = (f"{ctx.dataset.name} ({split} split), preset {base.preset}, input {h}x{w}; "
                   f"{losses_caption(measured)}; FLOPs = multiply-accumulates at {h}x{w}")
        table = ComparisonTable([_row(m) for m in measured], caption)
        write_table(table, runner.out, STEM)
        if measured:
            write_rgb_png(runner.path(PICTURE), qualitative(ctx.dataset, measured))
        runner.write_log("runs.json", [m.log() for m in measured], prepare_s=round(self.prepare_s, 1))
        return Outcome(table, OUTPUTS)

    def claims(self, ctx: Context, outcome: Outcome) -> list[Claim]:
        return compare_claims(outcome.value, self.title(ctx.protocol))

    def section(self, ctx: Context, outcome: Outcome) -> str:
        protocol = ctx.protocol
        parts = [f"## {self.title(protocol)}", "", outcome.value.to_markdown()]
        if protocol.name in PAPER_TABLES:
            parts.append(beside_the_paper(outcome.value, PAPER_TABLES[protocol.name][1],
                                          lambda r: (r.info.get("model"), r.input_method), ctx.dataset.depth_units,
                                          "m" if protocol.name == "kitti" else "mm"))
        return "\n".join([*parts, f"![Qualitative comparison]({PICTURE})", ""])


registry.register(Comparison())


def compare(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, models: Sequence[str] | None = None,
            input_methods: Sequence[str] | None = None, cache: str | Path | None = None,
            progress: bool = True, echo: Echo = print, prepare_s: float = 0.0) -> ComparisonTable:
    """Train or reuse every combination, evaluate each, write and return the table.

    Args:
        base: the configuration (preset + file + overrides); ``compare.models`` and
            ``compare.input_methods`` are the defaults of ``models`` and ``input_methods``.
        dataset: the dataset (:func:`msdpn_data.catalog.open_dataset`).
        out: the folder for the table files.
        cache: where runs live (default ``<out>/runs``); share it between comparisons to reuse.
        prepare_s: seconds spent preparing the dataset (generating synthetic data), for the log.
    """
    ctx = registry.context(base, dataset, out, cache=cache, progress=progress, echo=echo)
    return registry.run(Comparison(models, input_methods, prepare_s), ctx).value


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
                              depth_range_of(ckpt))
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


def compare_claims(table: ComparisonTable | None, source: str = "Table III") -> list[Claim]:
    """Table III / IV: MSDPN beats every other model with each input; the laser beats RGB alone;
    ref-d beats proj-d for MSDPN; MSDPN is the smallest of the paper's models."""
    rows = table.rows if table is not None else []
    out = []
    methods = list(dict.fromkeys(r.input_method for r in rows))
    for method in methods:
        for other in dict.fromkeys(r.info.get("model") for r in rows if r.input_method == method):
            if other in (None, "msdpn"):
                continue
            out.append(beats(source, f"MSDPN beats {other} with {method}",
                             ("msdpn", row_metrics(rows, model="msdpn", input=method)),
                             (other, row_metrics(rows, model=other, input=method))))
    msdpn = [r for r in rows if r.info.get("model") == "msdpn"]
    if any(r.input_method == "rgb" for r in msdpn):
        for method in (m for m in methods if m != "rgb"):
            out.append(beats(source, f"the laser ({method}) beats RGB alone",
                             (method, row_metrics(rows, model="msdpn", input=method)),
                             ("RGB", row_metrics(rows, model="msdpn", input="rgb"))))
    if {"proj-d", "ref-d"} <= set(methods):
        out.append(beats(source, "ref-d beats proj-d (MSDPN)",
                         ("ref-d", row_metrics(rows, model="msdpn", input="ref-d")),
                         ("proj-d", row_metrics(rows, model="msdpn", input="proj-d"))))
    sized = {r.info.get("model"): r for r in rows if r.params and r.info.get("model") in ("msdpn", "liao", "ma-karaman")}
    if "msdpn" in sized and len(sized) > 1:
        smallest = all(sized["msdpn"].params <= r.params and sized["msdpn"].macs <= r.macs for r in sized.values())
        sizes = ", ".join(f"{m}: {r.params / 1e6:.1f}M, {r.macs / 1e9:.1f}G" for m, r in sized.items())
        out.append(Claim(source, "MSDPN has the fewest params and FLOPs", AGREES if smallest else DISAGREES, sizes))
    return out


def _row(m: Measured) -> ResultRow:
    cfg = m.run.config
    return ResultRow(m.run.input_method, describe(m.run.model, cfg.builder_args), m.profile.backbone,
                     m.profile.params, m.profile.macs, cfg.size, m.result.overall,
                     {"model": m.run.model, "split": m.result.split, "loss": cfg.loss_kind,
                      "folder": str(m.run.folder), **m.timing})
