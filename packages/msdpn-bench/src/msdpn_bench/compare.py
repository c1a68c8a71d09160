"""Compare models x input methods on one dataset: train (or reuse), evaluate, tabulate.

Each combination trains into ``<cache>/<model>-<input method>-<key>``, where ``key`` hashes the
run's training settings and the store's identity (:meth:`RunConfig.key`,
:func:`msdpn_bench.data.identity`). A folder whose checkpoint is complete is reused as it is; a
partial one is resumed. The table goes to ``<out>/comparison.{md,csv,tex,json}``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import msdpn_models

from msdpn_bench import data as bench_data
from msdpn_bench.checkpoint import load_checkpoint
from msdpn_bench.config import RunConfig
from msdpn_bench.evaluate import EvalResult, evaluate
from msdpn_bench.models import BenchModelError, describe
from msdpn_bench.profile import profile
from msdpn_bench.tables import ComparisonTable, ResultRow
from msdpn_bench.train import LAST, train

#: The files :func:`compare` writes into its output folder.
OUTPUTS = ("comparison.md", "comparison.csv", "comparison.tex", "comparison.json")


@dataclass(frozen=True)
class RunPlan:
    """One model x input method of a comparison and where its run lives."""

    model: str
    input_method: str
    config: RunConfig
    folder: Path

    @classmethod
    def for_config(cls, cfg: RunConfig, identity: dict, cache: Path) -> RunPlan:
        """The run of ``cfg`` on the store ``identity``: ``<cache>/<model>-<input>-<key>``."""
        folder = cache / f"{cfg['model']}-{cfg['input_method']}-{cfg.key(identity)}"
        return cls(cfg["model"], cfg["input_method"], cfg, folder)

    def is_complete(self) -> bool:
        """True when the folder holds a finished run's checkpoint."""
        path = self.folder / LAST
        return path.is_file() and bool(load_checkpoint(path).meta.get("complete"))

    def ensure_trained(self, store: Path, *, progress: bool = True,
                       echo: Callable[[str], None] = print, what: str = "") -> bool:
        """Train (or resume) unless complete; returns True when the run was reused as it was."""
        if self.is_complete():
            echo(f"{what}: reusing {self.folder}")
            return True
        echo(f"{what}: training into {self.folder}")
        train(self.config, store, self.folder, resume=True, progress=progress)
        return False


def plan_runs(base: RunConfig, identity: dict, cache: Path, models: list[str] | None = None,
              input_methods: list[str] | None = None) -> list[RunPlan]:
    """Every requested combination with its cache folder; refuses unknown models or methods."""
    models = list(models or base["compare"]["models"])
    methods = list(input_methods or base["compare"]["input_methods"])
    known = msdpn_models.list_models()
    for name in models:
        if name not in known:
            raise BenchModelError(f"unknown model {name!r}; registered: {', '.join(known)}")
    plans = []
    for name in models:
        card = msdpn_models.get_card(name)
        for method in methods:
            if method not in card.input_methods:
                raise BenchModelError(f"model {name!r} does not take input method {method!r} "
                                      f"(it takes {', '.join(card.input_methods)})")
            plans.append(RunPlan.for_config(base.for_run(name, method), identity, cache))
    return plans


def compare(base: RunConfig, dataset: str | Path, out: str | Path, *, models: list[str] | None = None,
            input_methods: list[str] | None = None, cache: str | Path | None = None,
            data_root: str | Path | None = None, progress: bool = True,
            echo: Callable[[str], None] = print) -> ComparisonTable:
    """Train or reuse every combination, evaluate each, write and return the table.

    Args:
        base: the configuration (preset + file + overrides); ``compare.models`` and
            ``compare.input_methods`` are the defaults of ``models`` and ``input_methods``.
        dataset: a store path or a dataset name.
        out: the folder for the table files.
        cache: where runs live (default ``<out>/runs``); share it between comparisons to reuse.
        echo: where progress lines go.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache) if cache is not None else out / "runs"
    started, cpu_started = time.perf_counter(), time.process_time()
    store_path = bench_data.resolve(dataset, data_root)
    identity = bench_data.identity(store_path)
    prepare_s = round(time.perf_counter() - started, 1)  # generating synthetic data, if needed
    plans = plan_runs(base, identity, cache, models, input_methods)
    rows, log = [], []
    for i, plan in enumerate(plans, 1):
        what = f"[{i}/{len(plans)}] {plan.model} {plan.input_method}"
        t0 = time.perf_counter()
        cached = plan.ensure_trained(store_path, progress=progress, echo=echo, what=what)
        t1 = time.perf_counter()
        result = evaluate(plan.folder / LAST, store_path, data_root=data_root, progress=progress)
        prof = profile(plan.model, plan.config.size, plan.input_method, plan.config.model_args)
        label = describe(plan.model, plan.config.model_args)
        timing = {"train_s": round(t1 - t0, 2), "evaluate_s": round(time.perf_counter() - t1, 2),
                  "cached": cached}
        rows.append(_row(plan, result, prof.params, prof.macs, label, prof.backbone, timing))
        log.append({"model": plan.model, "input_method": plan.input_method, "folder": str(plan.folder),
                    **timing, "metrics": result.overall.as_dict()})
        m = result.overall
        echo(f"{what}: RMSE {m.rmse:.4g} {m.units}, REL {m.rel:.4f}, d1 {m.delta1:.2f}%")
    h, w = base.size
    split = rows[0].info["split"] if rows else base["data"]["eval_split"]
    caption = (f"{identity['dataset']} ({split} split), preset {base.preset}, input {h}x{w}; "
               f"FLOPs = multiply-accumulates at {h}x{w}")
    table = ComparisonTable(rows, caption)
    for name, text in zip(OUTPUTS, (table.to_markdown(), table.to_csv(), table.to_latex(), table.to_json()),
                          strict=True):
        (out / name).write_text(text)
    (out / "runs.json").write_text(json.dumps(
        {"dataset": identity, "store": str(store_path), "prepare_s": prepare_s,
         "wall_s": round(time.perf_counter() - started, 1), "cpu_s": round(time.process_time() - cpu_started, 1), "runs": log}, indent=2) + "\n")
    return table


def _row(plan: RunPlan, result: EvalResult, params: int, macs: int, label: str, backbone: str,
         timing: dict) -> ResultRow:
    return ResultRow(plan.input_method, label, backbone, params, macs, plan.config.size, result.overall,
                     {"split": result.split, "folder": str(plan.folder), **timing})
