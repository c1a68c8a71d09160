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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from msdpn_data.handle import DatasetHandle

from msdpn_bench.config import RunConfig
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.core import Echo
from msdpn_bench.experiments.registry import Context, Experiment, Outcome
from msdpn_bench.report import claims as c

REPORT = "report.md"


def applicable(ctx: Context) -> list[Experiment]:
    """The registered experiments that run on the context's dataset, in order."""
    return [e for e in registry.experiments(ctx.protocol.name) if e.applies(ctx)]


def dry_run(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, cache: str | Path | None = None,
            retrain: bool = False) -> list[dict[str, Any]]:
    """The plan of :func:`reproduce`: every run of every experiment, once (a run two experiments
    share is listed under the first), each with its estimated time here; nothing runs."""
    ctx = registry.context(base, dataset, out, cache=cache, retrain=retrain)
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
    """What :func:`reproduce` leaves: the report, and the claims it checked."""

    report: Path
    claims: list[c.Claim]


def reproduce(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, cache: str | Path | None = None,
              retrain: bool = False, progress: bool = True, echo: Echo = print) -> Reproduction:
    """Run every experiment of the dataset's protocol, then write ``<out>/report.md``.

    Args:
        base: the configuration (preset, protocol, file, overrides).
        dataset: the dataset (:func:`msdpn_data.catalog.open_dataset`).
        out: the folder for every table, figure and the report.
        cache: where runs live (default ``<out>/runs``), shared by every experiment.
        retrain: the scan study trains one model per point (see :mod:`~msdpn_bench.experiments.sweep`).

    Returns:
        The report's path and the claims it checked.
    """
    ctx = registry.context(base, dataset, out, cache=cache, retrain=retrain, progress=progress, echo=echo)
    started = time.perf_counter()
    done: list[tuple[Experiment, Outcome]] = []
    for experiment in applicable(ctx):
        echo(f"== {experiment.title(ctx.protocol)} ({time.perf_counter() - started:.0f} s so far)")
        done.append((experiment, registry.run(experiment, ctx)))
    text, checked = format_report(ctx, done, time.perf_counter() - started)
    path = ctx.runner.path(REPORT)
    path.write_text(text)
    return Reproduction(path, checked)


def format_report(ctx: Context, done: list[tuple[Experiment, Outcome]], seconds: float) -> tuple[str, list[c.Claim]]:
    """``report.md``'s text: what ran, each experiment's section, the claims, the files; and the
    claims."""
    base, protocol = ctx.base, ctx.protocol
    claims: list[c.Claim] = []
    parts = [f"# Reproducing MSDPN on {ctx.dataset.name}", "",
             f"Protocol: {protocol.what}. Preset `{base.preset}`, input {base.size[0]}x{base.size[1]}, "
             f"{base.optim.epochs} epochs; {seconds / 60:.1f} min on this machine (reused runs cost nothing).",
             "", "The paper's numbers are for its own data (KAIST RGBD-scan for Tables I-III, KITTI for "
             "Table IV): beside another dataset's, compare the orderings, not the values.", ""]
    for experiment, outcome in done:
        parts.append(experiment.section(ctx, outcome))
        claims += experiment.claims(ctx, outcome)
    files = [name for _, outcome in done for name in outcome.files]
    parts += ["## The paper's claims, checked", "", c.format_claims(claims),
              "## Files", "", *(f"- `{name}`" for name in files), ""]
    return "\n".join(parts), claims
