"""``msdpn-bench reproduce``: every experiment of the dataset's protocol, and one report.

The experiments are the registry's (:mod:`msdpn_bench.experiments.registry`): on indoor data
Tables I, II and III and the scan study (Fig. 5, both by dropout and by sensor resolution); on
KITTI Table IV; on NCLT the comparison of proj-d and ref-d and its per-date plot (Fig. 6). Every
experiment shares one run cache (``<out>/runs`` by default), so a run two tables need is trained
once, and a second ``reproduce`` resumes or reuses what the first left. ``report.md`` puts our
numbers beside the paper's and says, claim by claim, whether this run agrees
(:mod:`msdpn_bench.report.claims`); its figures sit beside it.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from msdpn_core.errors import MsdpnError
from msdpn_core.inputs import LASER_INPUT_METHODS
from msdpn_data.catalog import open_dataset
from msdpn_data.handle import DatasetHandle

from msdpn_bench.config import RunConfig, build_config
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.registry import Context, Experiment, Outcome
from msdpn_bench.experiments.runner import Echo, Runner
from msdpn_bench.protocols import KITTI
from msdpn_bench.report import claims as c

REPORT = "report.md"


def applicable(ctx: Context) -> list[Experiment]:
    """The registered experiments that run on the context's dataset, in order."""
    return [e for e in registry.experiments(ctx.protocol.name) if e.applies(ctx)]


def dry_run(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, cache: str | Path | None = None,
            retrain: bool = False, seeds: int = 1, budgets: Sequence[float] = (),
            init_from: Mapping[tuple[str, str], Path] | None = None) -> list[dict[str, Any]]:
    """The plan of :func:`reproduce`: every run of every experiment, once (a run two experiments
    share is listed under the first), each with its estimated time here; nothing runs."""
    ctx = registry.context(base, dataset, out, cache=cache, retrain=retrain, seeds=seeds, budgets=budgets,
                           init_from=init_from)
    entries: list[dict[str, Any]] = []
    seen: set[str] = set()
    for experiment in applicable(ctx):
        for entry in registry.dry_run(experiment, ctx):
            if entry["folder"] not in seen:
                seen.add(entry["folder"])
                entries.append({"experiment": experiment.title(ctx.protocol), **entry})
    return entries


@dataclass(frozen=True)
class Reproduction:
    """What :func:`reproduce` leaves: the report, and every claim of the paper it lists."""

    report: Path
    claims: list[c.Claim]


def reproduce(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, cache: str | Path | None = None,
              retrain: bool = False, progress: bool = True, echo: Echo = print, seeds: int = 1,
              budgets: Sequence[float] = (), init_from: Mapping[tuple[str, str], Path] | None = None) -> Reproduction:
    """Run every experiment of the dataset's protocol, then write ``<out>/report.md``.

    Args:
        base: the configuration (preset, protocol, file, overrides).
        dataset: the dataset (:func:`msdpn_data.catalog.open_dataset`).
        out: the folder for every table, figure and the report.
        cache: where runs live (default ``<out>/runs``), shared by every experiment.
        retrain: the scan study trains one model per point (see :mod:`~msdpn_bench.experiments.sweep`).
        progress: progress bars.
        echo: where the one-line progress reports go.
        seeds: seeds per row; claims are judged on the paired differences.
        budgets: training budgets; claims are judged at each, and each experiment writes its
            learning curves (``<stem>-curves.*``).
        init_from: the checkpoint each ``(model, input method)`` starts from (the paper's NCLT
            runs start from its KITTI model: :func:`kitti_starts`).

    Returns:
        The report's path and every claim of the paper, judged or not run.
    """
    ctx = registry.context(base, dataset, out, cache=cache, retrain=retrain, progress=progress, echo=echo,
                           seeds=seeds, budgets=budgets, init_from=init_from)
    started = time.perf_counter()
    done: list[tuple[Experiment, Outcome]] = []
    for experiment in applicable(ctx):
        echo(f"== {experiment.title(ctx.protocol)} ({time.perf_counter() - started:.0f} s so far)")
        done.append((experiment, registry.run(experiment, ctx, curves_prefix=f"{experiment.stem}-")))
    text, checked = format_report(ctx, done, time.perf_counter() - started)
    path = ctx.runner.path(REPORT)
    path.write_text(text)
    return Reproduction(path, checked)


def format_report(ctx: Context, done: list[tuple[Experiment, Outcome]], seconds: float) -> tuple[str, list[c.Claim]]:
    """``report.md``'s text: what ran, each experiment's section, every claim of the paper (of
    the experiments that ran here and those that did not), the files; and the claims."""
    base, protocol, runner = ctx.base, ctx.protocol, ctx.runner
    ran = {e.name: outcome for e, outcome in done}
    claims = [claim for e in registry.experiments() for claim in registry.judged(e, ctx, ran.get(e.name))]
    extras = [f"{runner.seeds} seeds per row" if runner.seeds > 1 else "",
              f"budgets {', '.join(f'{b:g}x' for b in runner.budgets)} of the preset's training samples"
              if runner.budgets else ""]
    parts = [f"# Reproducing MSDPN on {ctx.dataset.name}", "",
             f"Protocol: {protocol.what}. Preset `{base.preset}`, input {base.size[0]}x{base.size[1]}, "
             f"{base.optim.epochs} epochs{''.join(f'; {x}' for x in extras if x)}; {seconds / 60:.1f} min on this "
             "machine (reused runs cost nothing).",
             "", "The paper's numbers are for its own data (KAIST RGBD-scan for Tables I-III, KITTI for "
             "Table IV): beside another dataset's, compare the orderings, not the values.", ""]
    if runner.budgets:
        parts += ["With budgets, a point of a learning curve is each row's one run seen at that many samples, "
                  "with that run's schedule, not a separate short run (docs/reproducing.md).", ""]
    for experiment, outcome in done:
        parts.append(experiment.section(ctx, outcome.value))
        if runner.budgets:
            name = f"{experiment.stem}-curves.png"
            parts += [f"![{experiment.title(protocol)}: RMSE against training samples]({name})", ""]
    files = [name for _, outcome in done for name in outcome.files]
    parts += ["## The paper's claims, checked", "", c.format_claims(claims),
              "## Files", "", *(f"- `{name}`" for name in files), ""]
    return "\n".join(parts), claims


def kitti_starts(preset: str, config_file: Path | None, overrides: Sequence[str], cache: Path,
                 data_root: Path | None) -> dict[tuple[str, str], Path]:
    """The checkpoints of MSDPN's cached KITTI runs (this preset, file and overrides under the
    KITTI protocol, proj-d and ref-d) in ``cache``, when the catalogue's KITTI store is at hand:
    where the paper's NCLT runs start (Sec. IV-A). Empty when there are none."""
    try:
        kitti = open_dataset("kitti", data_root=data_root)
    except MsdpnError:
        return {}
    cfg = build_config(preset, config_file, overrides, protocol=KITTI)
    runner = Runner(kitti, cache.parent, cache=cache)
    starts = {}
    for method in LASER_INPUT_METHODS:
        run = runner.plan_run(cfg.for_run("msdpn", method))
        if run.is_complete():
            starts[("msdpn", method)] = run.checkpoint
    return starts
