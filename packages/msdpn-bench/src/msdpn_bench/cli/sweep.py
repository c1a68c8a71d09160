"""``msdpn-bench sweep-dropout``: RMSE and delta1 against the share of the scan's beams kept."""

from __future__ import annotations

from pathlib import Path

import click

from msdpn_bench.cli.options import default_out, echo_err, experiment_options, names, run_config


@click.command("sweep-dropout")
@experiment_options("results/<dataset>-<preset>-dropout")
@click.option("--model", default=None, help="Registered model (default: the preset's).")
@click.option("--keep-ratios", default="1.0,0.75,0.5,0.25,0.1", show_default=True,
              help="Shares of the scan's beams kept, comma-separated.")
@click.option("--input-methods", multiple=True, callback=names, help="Default: proj-d,ref-d.")
@click.option("--decimate-deg", type=float, default=None,
              help="First keep every k-th beam, this many degrees apart (1.0: an LDS-01 from a UST-20LX).")
@click.option("--device", default="auto", show_default=True, help="Where the runs are evaluated.")
def command(dataset: str, preset: str, config_file: Path | None, overrides: tuple[str, ...],
            model: str | None, keep_ratios: str, input_methods: list[str] | None,
            decimate_deg: float | None, out: Path | None, cache: Path | None, device: str,
            no_progress: bool, data_root: Path | None) -> None:
    """RMSE and delta1 against the scan keep ratio, proj-d vs ref-d (the paper's Fig. 5)."""
    from msdpn_core.inputs import LASER_INPUT_METHODS
    from msdpn_data.datasets import open_dataset

    from msdpn_bench.experiments.sweep import (
        OUTPUTS,
        check_options,
        parse_keep_ratios,
        sweep_dropout,
    )

    ratios = parse_keep_ratios(keep_ratios)
    methods = input_methods or LASER_INPUT_METHODS
    check_options(ratios, methods, decimate_deg)  # before any data is prepared
    cfg = run_config(preset, config_file, overrides)
    out = out or default_out(dataset, preset, "-dropout")
    points = sweep_dropout(cfg, open_dataset(dataset, data_root=data_root), out, keep_ratios=ratios,
                           input_methods=methods, model=model, decimate_deg=decimate_deg, cache=cache,
                           device=device, progress=not no_progress, echo=echo_err)
    click.echo(f"input_method,keep_ratio,rmse [{points[0].metrics.units}],delta1 [%]")
    for p in points:
        click.echo(f"{p.input_method},{p.keep_ratio:g},{p.metrics.rmse:.4g},{p.metrics.delta1:.2f}")
    echo_err(f"wrote {', '.join(str(out / name) for name in OUTPUTS)}")
