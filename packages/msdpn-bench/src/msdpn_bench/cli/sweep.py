"""``msdpn-bench sweep-dropout``: RMSE and delta1 as the 2D scan gets sparser (the paper's Fig. 5),
or as a multi-line LiDAR keeps fewer lines (``--mode lines``)."""

from __future__ import annotations

import json
from pathlib import Path

import click
from msdpn_core.lines import LINE_PROTOCOLS

from msdpn_bench.cli import options as opt


@click.command("sweep-dropout")
@opt.experiment_options("results/<dataset>-<preset>-<mode>")
@click.option("--model", default=None, help="Registered model (default: the preset's).")
@click.option("--mode", type=click.Choice(["dropout", "resolution", "lines"]), default="dropout", show_default=True,
              help="dropout: random beams dropped (--keep-ratios); resolution: decimation to a "
                   "sensor's angular resolution (--resolutions); lines: N lines of the store's "
                   "multi-line LiDAR instead of the 2D scan (--lines).")
@click.option("--keep-ratios", default="1.0,0.75,0.5,0.25,0.1", show_default=True,
              help="dropout mode: shares of the scan's beams kept, comma-separated.")
@click.option("--resolutions", default="0.25,0.5,1.0", show_default=True,
              help="resolution mode: degrees between beams (0.25: a Hokuyo UST-20LX; 1.0: an LDS-01).")
@click.option("--lines", "line_counts", default="1,4,16,64", show_default=True,
              help="lines mode: lines of the LiDAR kept, comma-separated.")
@click.option("--line-protocol", type=click.Choice(LINE_PROTOCOLS), default=None,
              help="lines mode: which lines: rings (true ring ids, the default where the store has "
                   "them), or the peers' pitch recipes ognidc, depthprompting, pitch-bins.")
@click.option("--retrain", is_flag=True,
              help="Train one model per point on scans thinned the same way (default: one model "
                   "per input method, trained on full scans, evaluated at every point).")
@click.option("--input-methods", multiple=True, callback=opt.names,
              help="Default: proj-d,ref-d (lines mode: proj-d).")
@click.option("--decimate-deg", type=float, default=None,
              help="dropout mode: first keep every k-th beam, this many degrees apart.")
@click.option("--device", default="auto", show_default=True, help="Where the runs are evaluated.")
@opt.budgets_option
def command(dataset: str, preset: str, config_file: Path | None, overrides: tuple[str, ...],
            out: Path | None, cache: Path | None, progress: bool, data_root: Path | None,
            dry_run: bool, as_json: bool, model: str | None, mode: str, keep_ratios: str, resolutions: str,
            line_counts: str, line_protocol: str | None, retrain: bool, input_methods: list[str] | None,
            decimate_deg: float | None, device: str, budgets: tuple[float, ...]) -> None:
    """RMSE and delta1 against the scan's density, proj-d vs ref-d, bridged and not (Fig. 5);
    or against the lines of a multi-line LiDAR (--mode lines)."""
    from msdpn_bench.experiments import registry
    from msdpn_bench.experiments import sweep as s

    parse = {"dropout": lambda: s.parse_keep_ratios(keep_ratios), "resolution": lambda: s.parse_resolutions(resolutions),
             "lines": lambda: s.parse_lines(line_counts)}
    # bad options fail before any data is prepared
    experiment = s.Sweep(mode, parse[mode](), input_methods, model, decimate_deg, line_protocol)
    handle = opt.dataset(dataset, data_root)
    cfg = opt.run_config(preset, config_file, overrides, handle)
    out = out or opt.default_out(handle, preset, f"-{mode}")
    ctx = registry.context(cfg, handle, out, cache=cache, retrain=retrain, progress=progress, echo=opt.echo_err,
                           device=device, budgets=budgets)
    if dry_run:
        opt.echo_plan(registry.dry_run(experiment, ctx), as_json)
        return
    points = registry.run(experiment, ctx).value
    if as_json:
        click.echo(json.dumps({"points": [p.as_row() for p in points]}, indent=2))
        return
    x = {"dropout": "keep_ratio", "resolution": "resolution_deg", "lines": "lines"}[mode]
    click.echo(f"curve,{x},rmse [{points[0].metrics.units}],delta1 [%]")
    for p in points:
        value = {"dropout": p.keep_ratio, "resolution": p.decimate_deg, "lines": p.lines}[mode]
        click.echo(f"{p.curve},{value:g},{p.metrics.rmse:.4g},{p.metrics.delta1:.2f}")
    opt.echo_err(f"wrote {', '.join(str(out / name) for name in s.outputs(mode))}")
