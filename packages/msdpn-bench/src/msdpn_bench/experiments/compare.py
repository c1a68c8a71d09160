"""Table III (Table IV on KITTI): every model x input method on one dataset, with params and FLOPs.

The table goes to ``<out>/comparison.{md,csv,tex,json}``, a qualitative comparison like the
paper's Figs. 8 and 9 to ``<out>/comparison.png`` and the runs' timings to ``<out>/runs.json``.
On NCLT the same runs are the comparison behind Fig. 6 (:mod:`~msdpn_bench.experiments.dates`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from msdpn_core.inputs import LASER_INPUT_METHODS
from msdpn_data.colour import DEPTH_MAP, depth_range
from msdpn_data.handle import DatasetHandle

from msdpn_bench import paper, run_views
from msdpn_bench.config import RunConfig
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.plan import Measured, Plan, flagged_note, seeds_note
from msdpn_bench.experiments.registry import Context
from msdpn_bench.experiments.runner import Echo
from msdpn_bench.model_cost import profile
from msdpn_bench.pictures import comparison_rows, scan_overlay, stack, write_rgb_png
from msdpn_bench.predict import load_predictor
from msdpn_bench.protocols import Protocol
from msdpn_bench.report.beside import beside_the_paper
from msdpn_bench.report.claims import (
    AGREES,
    DISAGREES,
    NOT_RUN,
    Claim,
    all_of,
    beats,
    not_run,
    row_metrics,
)
from msdpn_bench.report.tables import (
    LOSS_LABELS,
    ComparisonTable,
    ResultRow,
    table_files,
    write_table,
)
from msdpn_bench.run_models import describe

STEM = "comparison"
#: The qualitative comparison, like the paper's Figs. 8 and 9.
PICTURE = "comparison.png"
#: The files :func:`compare` writes into its output folder.
OUTPUTS = (*table_files(STEM), PICTURE)
#: The paper's table on each protocol, with its numbers.
PAPER_TABLES = {"indoor": ("Table III", paper.TABLE_III), "kitti": ("Table IV", paper.TABLE_IV)}
#: What the comparison is called on the protocols where the paper has no table.
OTHER_TITLES = {"nclt": "the comparison (Fig. 6's runs)",
                "kitti-dc": "KITTI depth completion, val_selection_cropped (Table IV's rows)"}


class Comparison(registry.Experiment):
    """Every model x input method (default: the configuration's ``compare`` lists).

    Args:
        models: the rows' models (default: the configuration's).
        input_methods: the rows' input methods (default: the configuration's).
        paper_rows: add the rows of the paper's table on the protocol (``reproduce`` does: its
            Table III has the baselines even where the preset compares msdpn alone).
        prepare_s: seconds spent preparing the dataset (generating synthetic data), for the log.
        colour_map: the depth colours of ``comparison.png`` (``msdpn_data.colour.COLOUR_MAPS``:
            turbo, or the paper's jet).
    """

    name = "compare"
    protocols = ("indoor", "kitti", "kitti-dc", "nclt")
    order = 10
    stem = STEM

    def __init__(self, models: Sequence[str] | None = None, input_methods: Sequence[str] | None = None,
                 paper_rows: bool = False, prepare_s: float = 0.0, colour_map: str = DEPTH_MAP) -> None:
        self.models, self.input_methods, self.paper_rows, self.prepare_s = models, input_methods, paper_rows, prepare_s
        self.colour_map = colour_map

    def title(self, protocol: Protocol) -> str:
        if protocol.name in PAPER_TABLES:
            return PAPER_TABLES[protocol.name][0]
        return OTHER_TITLES.get(protocol.name, "the comparison")

    def rows(self, ctx: Context) -> list[tuple[str, str]]:
        """``(model, input method)`` of every row."""
        base = ctx.base
        rows = [(m, method) for m in self.models or base.compare.models
                for method in self.input_methods or base.compare.input_methods]
        if self.paper_rows and ctx.protocol.name in PAPER_TABLES:
            rows += [r for r in PAPER_TABLES[ctx.protocol.name][1] if r not in rows]
        return rows

    def plan(self, ctx: Context) -> Plan:
        runs = [ctx.runner.plan_run(ctx.base.for_run(m, method), init_from=ctx.start_of(m, method))
                for m, method in self.rows(ctx)]
        return Plan.each_once([(f"{r.model} {r.input_method}", r) for r in runs])

    def value(self, ctx: Context, measured: Sequence[Measured]) -> ComparisonTable:
        base = ctx.base
        h, w = base.size
        split = measured[0].result.split if measured else base.data.eval_split
        tested = "" if ctx.test_dataset is ctx.dataset else f" of {ctx.test_dataset.label}"
        caption = (f"{ctx.dataset.name} ({split} split{tested}{flagged_note(measured)}), preset {base.preset}, "
                   f"input {h}x{w}{seeds_note(measured)}; {losses_caption(measured)}; "
                   f"FLOPs = multiply-accumulates at {h}x{w}")
        return ComparisonTable([_row(m) for m in measured], caption)

    def write(self, ctx: Context, measured: Sequence[Measured], value: ComparisonTable) -> tuple[str, ...]:
        runner = ctx.runner
        write_table(value, runner.out, STEM)
        if measured:
            write_rgb_png(runner.path(PICTURE), qualitative(ctx.test_dataset, measured, colour_map=self.colour_map))
        runner.write_log("runs.json", [m.log() for m in measured], prepare_s=round(self.prepare_s, 1))
        return OUTPUTS

    def claims(self, ctx: Context, value: ComparisonTable | None) -> list[Claim]:
        out = []
        for protocol, (name, _) in PAPER_TABLES.items():
            mine = compare_claims(value if ctx.protocol.name == protocol else None, name)
            if ctx.protocol.name != protocol:
                why = f"{name} is the {protocol} protocol's (this is {ctx.protocol.name} data)"
                mine = [not_run(c.source, c.text, why) if c.verdict == NOT_RUN else c for c in mine]
            out += mine
        return out

    def section(self, ctx: Context, value: ComparisonTable) -> str:
        protocol = ctx.protocol
        parts = [f"## {self.title(protocol)}", "", value.to_markdown()]
        if protocol.name in PAPER_TABLES:
            parts.append(beside_the_paper(value, PAPER_TABLES[protocol.name][1],
                                          lambda r: (r.info.get("model"), r.input_method), ctx.test_dataset.depth_units,
                                          "m" if protocol.name == "kitti" else "mm",
                                          quoted=paper.QUOTED, differs=_differs))
        return "\n".join([*parts, f"![Qualitative comparison]({PICTURE})", ""])


registry.register(Comparison(paper_rows=True))


def _differs(row: ResultRow) -> str:
    """How our row's network differs from the paper's row it stands beside."""
    if row.info.get("model") == "msdpn":
        stages = int(row.info.get("model_args", {}).get("stages", 2))
        if stages != 2:
            return f"ours: {stages} stage(s); the paper's: 2 stages, CSFA"
    return ""


def compare(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, models: Sequence[str] | None = None,
            input_methods: Sequence[str] | None = None, cache: str | Path | None = None,
            progress: bool = True, echo: Echo = print, prepare_s: float = 0.0, seeds: int = 1,
            budgets: Sequence[float] = (), metrics: Sequence[str] = (), colour_map: str = DEPTH_MAP,
            test_dataset: DatasetHandle | None = None) -> ComparisonTable:
    """Train or reuse every combination, evaluate each, write and return the table.

    Args:
        base: the configuration (preset + file + overrides); ``compare.models`` and
            ``compare.input_methods`` are the defaults of ``models`` and ``input_methods``.
        dataset: the dataset (:func:`msdpn_data.catalog.open_dataset`).
        out: the folder for the table files.
        models: the rows' models.
        input_methods: the rows' input methods.
        cache: where runs live (default ``<out>/runs``); share it between comparisons to reuse.
        progress: progress bars.
        echo: where the one-line progress reports go.
        prepare_s: seconds spent preparing the dataset (generating synthetic data), for the log.
        seeds: seeds per row (the table shows their mean ± std).
        budgets: training budgets (learning curves, ``curves.*``).
        metrics: metric groups every evaluation adds, as the table's columns (``bands``,
            ``edges``; ``kitti-dc`` is on by default on that dataset).
        colour_map: the depth colours of ``comparison.png`` (turbo; ``jet``: the paper's).
        test_dataset: evaluate on this store's evaluation split instead of ``dataset``'s (a
            robot's test recordings converted apart: no merge needed).
    """
    ctx = registry.context(base, dataset, out, cache=cache, progress=progress, echo=echo, seeds=seeds,
                           budgets=budgets, metrics=metrics, test_dataset=test_dataset)
    return registry.run(Comparison(models, input_methods, prepare_s=prepare_s, colour_map=colour_map), ctx).value


def qualitative(dataset: DatasetHandle, measured: Sequence[Measured], frames: int = 3,
                colour_map: str = DEPTH_MAP) -> np.ndarray:
    """The paper's qualitative comparison (Figs. 8 and 9) for a few test frames, evenly spread
    over the split: RGB with the scan over it, the ground truth and every row's prediction, on
    one depth scale per frame (the ground truth's) with its colour bar; under each prediction its
    error, on one error scale per frame, with its bar (:func:`~msdpn_bench.pictures.comparison_rows`)."""
    runs = [m.run for m in measured]
    first = run_views.view(runs[0].config, dataset, runs[0].config.data.eval_split, train=False)
    picks = np.unique(np.linspace(0, len(first) - 1, min(frames, len(first))).round().astype(int))
    predictions = []
    for run in runs:
        predictor = load_predictor(checkpoint=run.checkpoint)
        view = run_views.view(run.config, dataset, run.config.data.eval_split, train=False)
        predictions.append([predictor.predict_sample(view[int(i)]) for i in picks])
    names = [f"{r.model} {r.input_method}" for r in runs]
    lines = runs[0].config.data.lines
    laser = "RGB + scan" if lines is None else f"RGB + {lines} lines"
    rows = []
    for k, i in enumerate(picks):
        sample = first[int(i)]
        rgb = np.ascontiguousarray(sample["rgb"].numpy().transpose(1, 2, 0))  # (H, W, 3) uint8
        gt = sample["gt"][0].numpy()
        lo, hi = depth_range(gt, predictions[0][k])
        rows += comparison_rows(scan_overlay(rgb, sample["proj_d"][0].numpy(), lo, hi, colour_map), gt,
                                [p[k] for p in predictions], names, (lo, hi), colour_map, laser)
    return stack(rows)


def losses_caption(measured: Sequence[Measured]) -> str:
    """Which loss each model trained with, e.g. ``"loss: liao (L_r + L_c) for liao, l1 (L_r) for the
    others"``."""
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


#: The rows whose claims each paper table makes: ``(other model, input method)`` MSDPN beats.
RIVALS = {"Table III": [("liao", "proj-d"), ("ma-karaman", "proj-d"), ("liao", "ref-d"), ("ma-karaman", "ref-d")],
          "Table IV": [("liao", "proj-d"), ("ma-karaman", "proj-d"), ("cheng-cspn", "proj-d"), ("ma-karaman", "rgb")]}


def compare_claims(table: ComparisonTable | None, source: str = "Table III") -> list[Claim]:
    """Every claim of Table III (or IV): MSDPN beats each other model with each input; the
    laser beats RGB alone; on Table IV, MSDPN has the highest δ1 with proj-d (Sec. V-C); on
    Table III, ref-d beats proj-d for MSDPN; MSDPN is the smallest of the paper's models
    (computed from the architectures, whatever was trained)."""
    rows = table.rows if table is not None else []
    where = " on KITTI" if source == "Table IV" else ""  # the two tables' claims, told apart
    out = []
    for other, method in RIVALS[source]:
        quoted = " (the paper's row is quoted from Ma and Karaman)" if (other, method) in paper.QUOTED else ""
        out.append(beats(source, f"MSDPN beats {other} with {method}{where}{quoted}",
                         ("msdpn", row_metrics(rows, model="msdpn", input=method)),
                         (other, row_metrics(rows, model=other, input=method))))
    for method in ("proj-d",) if source == "Table IV" else LASER_INPUT_METHODS:
        out.append(beats("Table IV" if source == "Table IV" else "Sec. V", f"the laser ({method}) beats RGB alone{where}",
                         (method, row_metrics(rows, model="msdpn", input=method)),
                         ("RGB", row_metrics(rows, model="msdpn", input="rgb"))))
    if source == "Table IV":  # Sec. V-C: "our MSDPN yields smaller RMSE and higher δ1 compared to other methods"
        msdpn = ("msdpn", row_metrics(rows, model="msdpn", input="proj-d"))
        out.append(all_of("Sec. V-C", "MSDPN has a higher δ1 than the other methods with proj-d on KITTI", [
            beats("Sec. V-C", f"a higher δ1 than {other}", msdpn, (other, row_metrics(rows, model=other, input=method)),
                  metric="delta1")
            for other, method in RIVALS[source] if method == "proj-d"]))
    if source == "Table III":
        out.append(beats(source, "ref-d beats proj-d (MSDPN)", ("ref-d", row_metrics(rows, model="msdpn", input="ref-d")),
                         ("proj-d", row_metrics(rows, model="msdpn", input="proj-d"))))
        out.append(size_claim(source))
    return out


def size_claim(source: str) -> Claim:
    """MSDPN (2 stages, CSFA) has fewer params and FLOPs than Liao et al. and Ma and Karaman, at
    the paper's 228x304: counted from the architectures, not from a training run."""
    sizes = {name: profile(name, (228, 304), "proj-d") for name in ("msdpn", "liao", "ma-karaman")}
    smallest = all(sizes["msdpn"].params <= p.params and sizes["msdpn"].macs <= p.macs for p in sizes.values())
    evidence = ("computed from the architectures at 228x304, not from training: " +
                ", ".join(f"{m}: {p.params / 1e6:.1f}M, {p.macs / 1e9:.1f}G" for m, p in sizes.items()))
    return Claim(source, "MSDPN has the fewest params and FLOPs", AGREES if smallest else DISAGREES, evidence)


def _row(m: Measured) -> ResultRow:
    cfg = m.run.config
    return ResultRow(m.run.input_method, describe(m.run.model, cfg.builder_args), m.profile.backbone,
                     m.profile.params, m.profile.macs, cfg.size, m.result.overall,
                     {"model": m.run.model, "model_args": cfg.builder_args, "split": m.result.split,
                      "loss": cfg.loss_kind, "folder": str(m.run.folder), **m.timing})
