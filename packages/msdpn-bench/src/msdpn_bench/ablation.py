"""The paper's ablation studies: Table I (loss x input method) and Table II (stages x CSFA).

Every row is one msdpn training run, a variant of the base configuration (preset, file,
``--set`` overrides): the variant's builder arguments are laid over ``model_args.msdpn`` and it
may set the loss. Runs are planned with :func:`msdpn_bench.compare.plan_runs`, so they live in
the same cache as ``compare``'s, keyed by their training settings: Table I's "L_r, ref-d" row and
Table II's "2xRes-18, connection + conv" row are one run, trained once. Tables are written with
:class:`~msdpn_bench.tables.ComparisonTable`'s writers to ``<out>/ablation-<table>.{md,csv,tex,json}``.
"""

from __future__ import annotations

import copy
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msdpn_models
from msdpn_core.errors import MsdpnError

from msdpn_bench import data as bench_data
from msdpn_bench.compare import RunPlan, plan_runs
from msdpn_bench.config import RunConfig
from msdpn_bench.evaluate import evaluate
from msdpn_bench.profile import profile
from msdpn_bench.tables import INPUT_LABELS, ComparisonTable, ResultRow
from msdpn_bench.train import LAST, train

MODEL = "msdpn"
TABLES = ("loss", "csfa")
#: How the paper writes the losses of Table I.
LOSS_LABELS = {"liao": "L_r + L_c", "l1": "L_r"}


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
        cfg = copy.deepcopy(base.data)
        cfg["model"], cfg["input_method"], cfg["loss"] = MODEL, self.input_method, self.loss
        args = {**(cfg["model_args"].get(MODEL) or {}), **self.model_args}
        defaults = msdpn_models.get_card(MODEL).defaults
        cfg["model_args"][MODEL] = {k: v for k, v in args.items() if k not in defaults or defaults[k] != v}
        return RunConfig(cfg, base.preset)


def loss_variants(input_methods: Sequence[str] = ("proj-d", "ref-d")) -> list[Variant]:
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
        if method not in ("proj-d", "ref-d"):
            raise AblationError(f"input method {method!r}: the ablations compare proj-d and ref-d")
    if table == "loss":
        found = loss_variants(tuple(input_methods or ("proj-d", "ref-d")))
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


class AblationTable(ComparisonTable):
    """The ablation rows in the paper's order and label columns; numbers as in Table III.

    Table I's labels are Loss, Input, Backbone; Table II's are Stages, Connection, Conv.
    (each row's ``info`` holds ``loss``, ``stages`` and ``csfa``).
    """

    def __init__(self, table: str, rows: Sequence[ResultRow], caption: str = "") -> None:
        super().__init__(rows, caption)
        self.table = table
        self.rows = list(rows)  # the paper's order, not grouped by input method

    @property
    def label_headers(self) -> list[str]:
        """The three label columns."""
        return ["Loss", "Input", "Backbone"] if self.table == "loss" else ["Stages", "Connection", "Conv."]

    def _label_cells(self, row: ResultRow) -> list[str]:
        info = row.info
        if self.table == "loss":
            return [LOSS_LABELS[info["loss"]], INPUT_LABELS[row.input_method], row.backbone]
        return [row.backbone, "✓" if info["csfa"] in ("connection", "conv") else "",
                "✓" if info["csfa"] == "conv" else ""]

    def latex_label_cells(self, row: ResultRow) -> list[str]:
        """The label cells in LaTeX: math for the losses, ``\\checkmark`` for CSFA parts."""
        info = row.info
        if self.table == "loss":
            loss = {"liao": r"$L_{r} + L_{c}$", "l1": r"$L_{r}$"}[info["loss"]]
            return [loss, rf"\texttt{{{row.input_method}}}", row.backbone.replace("x", r"$\times$")]
        return [row.backbone.replace("x", r"$\times$"),
                r"\checkmark" if info["csfa"] in ("connection", "conv") else "",
                r"\checkmark" if info["csfa"] == "conv" else ""]


def train_or_reuse(plan: RunPlan, store_path: Path, *, data_root: str | Path | None = None,
                   progress: bool = True, echo: Callable[[str], None] = print,
                   what: str = "") -> bool:
    """Make sure ``plan.folder`` holds a finished run: reuse it, resume it or train it.

    Returns:
        True when a finished run was reused.
    """
    if plan.is_complete():
        echo(f"{what}: reusing {plan.folder}")
        return True
    echo(f"{what}: training into {plan.folder}")
    train(plan.config, store_path, plan.folder, resume=True, data_root=data_root, progress=progress)
    return False


def outputs(table: str) -> tuple[str, ...]:
    """The files :func:`ablation` writes for ``table``."""
    return tuple(f"ablation-{table}.{ext}" for ext in ("md", "csv", "tex", "json"))


def ablation(base: RunConfig, dataset: str | Path, table: str, out: str | Path, *,
             input_methods: Sequence[str] | None = None, rows: Sequence[str] | None = None,
             cache: str | Path | None = None, data_root: str | Path | None = None,
             progress: bool = True, echo: Callable[[str], None] = print) -> AblationTable:
    """Train (or reuse) every row of ``table``, evaluate each, write and return the table.

    Args:
        base: the configuration (preset + file + overrides) every row starts from.
        dataset: a store path or a dataset name.
        table: ``"loss"`` (Table I) or ``"csfa"`` (Table II).
        out: the folder for the table files.
        input_methods: see :func:`variants`.
        rows: only these rows (see :func:`variants`).
        cache: where runs live (default ``<out>/runs``); share it with ``compare`` to reuse.
        echo: where progress lines go.
    """
    chosen = variants(table, input_methods, rows)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache) if cache is not None else out / "runs"
    started = time.perf_counter()
    store_path = bench_data.resolve(dataset, data_root)
    identity = bench_data.identity(store_path)
    results, log = [], []
    for i, variant in enumerate(chosen, 1):
        (plan,) = plan_runs(variant.config(base), identity, cache, [MODEL], [variant.input_method])
        what = f"[{i}/{len(chosen)}] {variant.name}"
        t0 = time.perf_counter()
        cached = train_or_reuse(plan, store_path, data_root=data_root, progress=progress, echo=echo, what=what)
        t1 = time.perf_counter()
        result = evaluate(plan.folder / LAST, store_path, data_root=data_root, progress=progress)
        args = plan.config.model_args
        prof = profile(MODEL, plan.config.size, variant.input_method, args)
        info = {"row": variant.name, "loss": variant.loss, "stages": variant.stages, "csfa": variant.csfa,
                "model_args": args, "split": result.split, "folder": str(plan.folder),
                "train_s": round(t1 - t0, 2), "evaluate_s": round(time.perf_counter() - t1, 2),
                "cached": cached}
        label = f"{MODEL} (N={variant.stages}, CSFA {variant.csfa}, {LOSS_LABELS[variant.loss]})"
        results.append(ResultRow(variant.input_method, label, f"{variant.stages}xRes-18", prof.params,
                                 prof.macs, plan.config.size, result.overall, info))
        log.append({**info, "input_method": variant.input_method, "metrics": result.overall.as_dict()})
        m = result.overall
        echo(f"{what}: RMSE {m.rmse:.4g} {m.units}, REL {m.rel:.4f}, d1 {m.delta1:.2f}%")
    h, w = base.size
    split = results[0].info["split"]
    what = "loss x input method (N=2)" if table == "loss" else f"stages x CSFA ({chosen[0].input_method})"
    caption = (f"Ablation, {what}: {identity['dataset']} ({split} split), preset {base.preset}, "
               f"input {h}x{w}; RMSE in {results[0].metrics.units}, deltas in %, "
               f"FLOPs = multiply-accumulates at {h}x{w}")
    result_table = AblationTable(table, results, caption)
    texts = (result_table.to_markdown(), result_table.to_csv(), result_table.to_latex(), result_table.to_json())
    for name, text in zip(outputs(table), texts, strict=True):
        (out / name).write_text(text)
    (out / f"ablation-{table}-runs.json").write_text(json.dumps(
        {"dataset": identity, "store": str(store_path), "wall_s": round(time.perf_counter() - started, 1),
         "runs": log}, indent=2, default=str) + "\n")
    return result_table
