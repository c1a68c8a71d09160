"""``msdpn-bench reproduce``: every experiment the dataset supports, and one report."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import click

from msdpn_bench.cli import options as opt


@click.command("reproduce")
@opt.experiment_options("results/<dataset>-<preset>-reproduce")
@click.option("--retrain", is_flag=True, help="The scan study trains one model per point (see sweep-dropout).")
def command(dataset: str, preset: str, config_file: Path | None, overrides: tuple[str, ...], out: Path | None,
            cache: Path | None, progress: bool, data_root: Path | None, dry_run: bool, as_json: bool,
            retrain: bool) -> None:
    """Tables I-III (IV on KITTI), the scan study and, on NCLT, Fig. 6: one report, report.md,
    with our numbers beside the paper's and each of its claims checked."""
    from msdpn_bench.experiments import reproduce as r

    handle = opt.dataset(dataset, data_root)
    cfg = opt.run_config(preset, config_file, overrides, handle)
    out = out or opt.default_out(handle, preset, "-reproduce")
    if dry_run:
        opt.echo_plan(r.dry_run(cfg, handle, out, cache=cache, retrain=retrain), as_json)
        return
    done = r.reproduce(cfg, handle, out, cache=cache, retrain=retrain, progress=progress, echo=opt.echo_err)
    if as_json:
        click.echo(json.dumps({"report": str(done.report), "claims": [dataclasses.asdict(c) for c in done.claims]},
                              indent=2))
    else:
        click.echo(done.report.read_text(), nl=False)
    opt.echo_err(f"wrote {done.report}")
