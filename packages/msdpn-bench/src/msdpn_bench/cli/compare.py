"""``msdpn-bench compare``: Table III, every model x input method."""

from __future__ import annotations

import time
from pathlib import Path

import click

from msdpn_bench.cli import options as opt


@click.command("compare")
@opt.experiment_options("results/<dataset>-<preset>")
@click.option("--models", multiple=True, callback=opt.names, help="Models, comma-separated or repeated.")
@click.option("--input-methods", multiple=True, callback=opt.names, help="Input methods, comma-separated or repeated.")
@click.option("--test-dataset", default=None, metavar="NAME|PATH",
              help="Evaluate on this store's test split instead of --dataset's (training and test recordings "
                   "converted into separate stores: no merge needed).")
@opt.seeds_option
@opt.budgets_option
@opt.metrics_option
@click.option("--colour-map", type=click.Choice(["turbo", "jet"]), default="turbo", show_default=True,
              help="comparison.png's depth colours: turbo (near = dark blue, far = dark red) or the paper's "
                   "jet (near = red, far = blue).")
def command(dataset: str, preset: str, config_file: Path | None, overrides: tuple[str, ...],
            models: list[str] | None, input_methods: list[str] | None, test_dataset: str | None, out: Path | None,
            cache: Path | None, progress: bool, data_root: Path | None, dry_run: bool, as_json: bool,
            seeds: int, budgets: tuple[float, ...], metrics: tuple[str, ...], colour_map: str) -> None:
    """Train (or reuse) every model x input method, evaluate, write the paper's Table III (with
    --metrics, the error by distance from the laser's row and at depth boundaries as columns)."""
    from msdpn_core.inputs import INPUT_METHODS

    from msdpn_bench.config import ConfigError
    from msdpn_bench.experiments import compare as c
    from msdpn_bench.experiments import registry

    for method in input_methods or []:
        if method not in INPUT_METHODS:
            raise ConfigError(f"--input-methods: {method!r} is not one of {', '.join(INPUT_METHODS)}")
    start = time.perf_counter()
    handle = opt.dataset(dataset, data_root)
    tested = opt.dataset(test_dataset, data_root) if test_dataset is not None else None
    prepare_s = time.perf_counter() - start
    cfg = opt.run_config(preset, config_file, overrides, handle)
    out = out or opt.default_out(handle, preset)
    if dry_run:
        ctx = registry.context(cfg, handle, out, cache=cache, seeds=seeds, budgets=budgets, metrics=metrics,
                               test_dataset=tested)
        opt.echo_plan(registry.dry_run(c.Comparison(models, input_methods), ctx), as_json)
        return
    table = c.compare(cfg, handle, out, models=models, input_methods=input_methods, cache=cache,
                      progress=progress, echo=opt.echo_err, prepare_s=prepare_s, seeds=seeds, budgets=budgets,
                      metrics=metrics, colour_map=colour_map, test_dataset=tested)
    click.echo(table.to_json() if as_json else table.to_markdown(), nl=False)
    opt.echo_err(f"wrote {', '.join(str(out / name) for name in c.OUTPUTS)}")
