"""``msdpn-bench reproduce``: every experiment the dataset's protocol supports, and one report.

On indoor data: Tables I, II and III and the scan study (Fig. 5, both by dropout and by sensor
resolution); on KITTI: Table IV; on NCLT: the comparison of proj-d and ref-d and its per-date
plot (Fig. 6). Every experiment shares one run cache (``<out>/runs`` by default), so a run two
tables need is trained once, and a second ``reproduce`` resumes or reuses what the first left.
``report.md`` puts our numbers beside the paper's and says, claim by claim, whether this run
agrees (:mod:`msdpn_bench.report.claims`); its figures sit beside it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from msdpn_core.inputs import LASER_INPUT_METHODS
from msdpn_data.datasets import DatasetHandle

from msdpn_bench import paper
from msdpn_bench.config import RunConfig
from msdpn_bench.evaluate import EvalResult
from msdpn_bench.experiments import ablation, compare, sweep
from msdpn_bench.experiments.core import Echo, Experiment
from msdpn_bench.protocols import KITTI, NCLT, Protocol, protocol_for
from msdpn_bench.report import claims as c
from msdpn_bench.report.plots import plot_per_sequence
from msdpn_bench.report.tables import ComparisonTable

REPORT = "report.md"
DATES_PICTURE = "dates.png"


@dataclass
class Results:
    """What the experiments of a reproduction produced (``None``: not run)."""

    compare: ComparisonTable | None = None
    loss: ComparisonTable | None = None
    csfa: ComparisonTable | None = None
    dropout: list[sweep.SweepPoint] | None = None
    resolution: list[sweep.SweepPoint] | None = None
    dates: dict[str, EvalResult] | None = None
    files: list[str] = field(default_factory=list)


def resolutions_for(dataset: DatasetHandle) -> list[float]:
    """The sensor resolutions of the study (:data:`~msdpn_bench.experiments.sweep.DEFAULT_RESOLUTIONS`)
    that the dataset's laser is fine enough to be decimated to."""
    usable = []
    for deg in sweep.DEFAULT_RESOLUTIONS:
        try:
            sweep.check_decimation(dataset, math.radians(deg), "--resolutions")
        except sweep.SweepError:
            continue
        usable.append(deg)
    return usable


def dry_run(base: RunConfig, dataset: DatasetHandle, out: str | Path, *, cache: str | Path | None = None,
            retrain: bool = False) -> list[dict[str, Any]]:
    """The plan of :func:`reproduce`: every run of every experiment, once (a run two experiments
    share is listed under the first), each with its estimated time here; nothing runs."""
    protocol = protocol_for(dataset.name)
    cache = Path(cache) if cache is not None else Path(out) / "runs"
    entries: list[dict[str, Any]] = []
    seen: set[str] = set()

    def add(experiment: str, planned: Sequence[dict[str, Any]]) -> None:
        for entry in planned:
            if entry["folder"] not in seen:
                seen.add(entry["folder"])
                entries.append({"experiment": experiment, **entry})

    if "compare" in protocol.experiments or "dates" in protocol.experiments:
        add(_table(protocol), compare.dry_run(base, dataset, out, cache=cache))
    if "loss" in protocol.experiments:
        add("Table I", ablation.dry_run(base, dataset, "loss", out, cache=cache))
    if "csfa" in protocol.experiments:
        add("Table II", ablation.dry_run(base, dataset, "csfa", out, cache=cache))
    if "dropout" in protocol.experiments:
        add("Fig. 5", sweep.dry_run(base, dataset, out, values=sweep.DEFAULT_KEEP_RATIOS, retrain=retrain, cache=cache))
        resolutions = resolutions_for(dataset)
        if resolutions:
            add("Fig. 5 (resolution)", sweep.dry_run(base, dataset, out, mode="resolution", values=resolutions,
                                                     retrain=retrain, cache=cache))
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
        dataset: the dataset (:func:`msdpn_data.datasets.open_dataset`).
        out: the folder for every table, figure and the report.
        cache: where runs live (default ``<out>/runs``), shared by every experiment.
        retrain: the scan study trains one model per point (see :mod:`~msdpn_bench.experiments.sweep`).

    Returns:
        The report's path and the claims it checked.
    """
    out = Path(out)
    cache = Path(cache) if cache is not None else out / "runs"
    protocol = protocol_for(dataset.name)
    started = time.perf_counter()
    results = Results()
    common: dict[str, Any] = {"cache": cache, "progress": progress, "echo": echo}

    def stage(name: str) -> None:
        echo(f"== {name} ({time.perf_counter() - started:.0f} s so far)")

    if "compare" in protocol.experiments or "dates" in protocol.experiments:
        stage(_table(protocol))
        results.compare = compare.compare(base, dataset, out, **common)
        results.files += list(compare.OUTPUTS)
    if "loss" in protocol.experiments:
        stage("Table I")
        results.loss = ablation.ablation(base, dataset, "loss", out, **common)
        results.files += list(ablation.outputs("loss"))
    if "csfa" in protocol.experiments:
        stage("Table II")
        results.csfa = ablation.ablation(base, dataset, "csfa", out, **common)
        results.files += list(ablation.outputs("csfa"))
    if "dropout" in protocol.experiments:
        stage("Fig. 5")
        results.dropout = sweep.sweep_dropout(base, dataset, out, values=sweep.DEFAULT_KEEP_RATIOS,
                                              retrain=retrain, **common)
        results.files += list(sweep.outputs("dropout"))
        resolutions = resolutions_for(dataset)
        if resolutions:
            results.resolution = sweep.sweep_dropout(base, dataset, out, mode="resolution", values=resolutions,
                                                     retrain=retrain, **common)
            results.files += list(sweep.outputs("resolution"))
    if "dates" in protocol.experiments:
        stage("Fig. 6")
        results.dates = _dates(base, dataset, out, cache, progress, echo)
        results.files.append(DATES_PICTURE)
    text, checked = format_report(results, dataset, base, protocol, time.perf_counter() - started)
    path = out / REPORT
    path.write_text(text)
    return Reproduction(path, checked)


def _table(protocol: Protocol) -> str:
    return "Table IV" if protocol is KITTI else "the comparison (Fig. 6's runs)" if protocol is NCLT else "Table III"


def _dates(base: RunConfig, dataset: DatasetHandle, out: Path, cache: Path, progress: bool,
           echo: Echo) -> dict[str, EvalResult]:
    """MSDPN's proj-d and ref-d runs of the comparison, per test date (the paper's Fig. 6)."""
    exp = Experiment(dataset, out, cache=cache, progress=progress, echo=echo)
    results = {}
    for method in LASER_INPUT_METHODS:
        run = exp.plan(base.for_run("msdpn", method))
        exp.train(run, f"msdpn {method}")
        results[f"msdpn {method}"] = exp.evaluate(run)
    plot_per_sequence(results, exp.path(DATES_PICTURE), title=f"{dataset.name} [{base.data.eval_split}], per date")
    return results


def _beside(table: ComparisonTable | None, reported: dict[Any, paper.PaperRow], key: Any, units: str,
            paper_units: str) -> str:
    """Our rows beside the paper's: RMSE (each in its own unit), REL and delta_1."""
    if table is None:
        return ""
    ours, theirs = (0 if u == "mm" else 3 for u in (units, paper_units))
    lines = ["Beside the paper:", "",
             f"| row | RMSE paper [{paper_units}] | RMSE ours [{units}] | REL paper | REL ours | δ1 paper [%] | δ1 ours [%] |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for row in table.rows:
        p, m = reported.get(key(row)), row.metrics
        lines.append(f"| {row.method} {row.input_method} | {_num(p and p.rmse, theirs)} | {_num(m.rmse, ours)} | "
                     f"{_num(p and p.rel, 3)} | {_num(m.rel, 3)} | {_num(p and p.delta1, 1)} | {_num(m.delta1, 1)} |")
    return "\n".join(lines) + "\n"


def _num(value: float | None, digits: int) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.{digits}f}"


def format_report(results: Results, dataset: DatasetHandle, base: RunConfig, protocol: Protocol,
                  seconds: float) -> tuple[str, list[c.Claim]]:
    """``report.md``'s text: what ran, our tables beside the paper's, the claims, the figures;
    and the claims."""
    units = dataset.depth_units
    kitti = protocol is KITTI
    claims: list[c.Claim] = []
    parts = [f"# Reproducing MSDPN on {dataset.name}", "",
             f"Protocol: {protocol.what}. Preset `{base.preset}`, input {base.size[0]}x{base.size[1]}, "
             f"{base.optim.epochs} epochs; {seconds / 60:.1f} min on this machine (reused runs cost nothing).",
             "", "The paper's numbers are for its own data (KAIST RGBD-scan for Tables I-III, KITTI for "
             "Table IV): beside another dataset's, compare the orderings, not the values.", ""]
    if results.compare is not None:
        name = "Table IV" if kitti else "Table III"
        parts += [f"## {name}", "", results.compare.to_markdown(),
                  _beside(results.compare, paper.TABLE_IV if kitti else paper.TABLE_III,
                          lambda r: (r.info.get("model"), r.input_method), units, "m" if kitti else "mm"),
                  f"![Qualitative comparison]({compare.PICTURE})", ""]
        claims += c.compare_claims(results.compare, name)
    if results.loss is not None:
        parts += ["## Table I", "", results.loss.to_markdown(),
                  _beside(results.loss, paper.TABLE_I, lambda r: (r.info["loss"], r.input_method), units, "mm")]
        claims += c.loss_claims(results.loss)
    if results.csfa is not None:
        parts += ["## Table II", "", results.csfa.to_markdown(),
                  _beside(results.csfa, paper.TABLE_II, lambda r: r.info["row"], units, "mm")]
        claims += c.csfa_claims(results.csfa)
    if results.dropout is not None:
        parts += ["## Fig. 5: the scan study", "", f"The paper: {paper.FIGURE_CLAIMS['fig5']}.", "",
                  "![RMSE against the beams kept](dropout_rmse.png) ![δ1 against the beams kept](dropout_delta1.png)", ""]
        claims += c.dropout_claims(results.dropout)
        if results.resolution is not None:
            parts += ["![RMSE against the sensor resolution](resolution_rmse.png) "
                      "![δ1 against the sensor resolution](resolution_delta1.png)", ""]
            claims += c.resolution_claims(results.resolution)
    if results.dates is not None:
        parts += ["## Fig. 6: per test date", "", f"The paper: {paper.FIGURE_CLAIMS['fig6']}.", "",
                  f"![RMSE and δ1 per date]({DATES_PICTURE})", ""]
        claims += c.dates_claims(results.dates)
    parts += ["## The paper's claims, checked", "", c.format_claims(claims),
              "## Files", "", *(f"- `{name}`" for name in results.files), ""]
    return "\n".join(parts), claims
