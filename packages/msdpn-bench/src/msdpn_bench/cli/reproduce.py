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
@opt.seeds_option
@opt.budgets_option
@click.option("--init-from", "init_from", multiple=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Start the runs of this checkpoint's model and input method from it (repeatable; on NCLT, "
                   "as the paper does, the KITTI runs; default there: the KITTI runs cached in --cache).")
def command(dataset: str, preset: str, config_file: Path | None, overrides: tuple[str, ...], out: Path | None,
            cache: Path | None, progress: bool, data_root: Path | None, dry_run: bool, as_json: bool,
            retrain: bool, seeds: int, budgets: tuple[float, ...], init_from: tuple[Path, ...]) -> None:
    """Tables I-III (IV on KITTI), the scan study and, on NCLT, Fig. 6: one report, report.md,
    with our numbers beside the paper's and every claim of the paper checked or said not run."""
    from msdpn_bench.checkpoint import checkpoint_meta
    from msdpn_bench.experiments import reproduce as r
    from msdpn_bench.protocols import NCLT, protocol_for

    handle = opt.dataset(dataset, data_root)
    cfg = opt.run_config(preset, config_file, overrides, handle)
    out = out or opt.default_out(handle, preset, "-reproduce")
    starts = {}
    for path in init_from:
        meta = checkpoint_meta(path)
        starts[(str(meta["model"]), str(meta["input_method"]))] = path
    if not starts and protocol_for(handle.name) is NCLT:
        starts = r.kitti_starts(preset, config_file, overrides, cache or out / "runs", data_root)
    options = {"cache": cache, "retrain": retrain, "seeds": seeds, "budgets": budgets, "init_from": starts}
    if dry_run:
        opt.echo_plan(r.dry_run(cfg, handle, out, **options), as_json)
        return
    done = r.reproduce(cfg, handle, out, progress=progress, echo=opt.echo_err, **options)
    if as_json:
        click.echo(json.dumps({"report": str(done.report), "claims": [dataclasses.asdict(c) for c in done.claims]},
                              indent=2))
    else:
        click.echo(done.report.read_text(), nl=False)
    opt.echo_err(f"wrote {done.report}")
