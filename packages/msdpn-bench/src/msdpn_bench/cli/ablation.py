"""``msdpn-bench ablation``: the paper's Table I (loss) or Table II (stages and CSFA)."""

from __future__ import annotations

from pathlib import Path

import click

from msdpn_bench.cli import options as opt


@click.command("ablation")
@opt.experiment_options("results/<dataset>-<preset>")
@click.option("--table", type=click.Choice(["loss", "csfa"]), required=True,
              help="loss: Table I (loss x input method); csfa: Table II (stages x CSFA).")
@click.option("--input-methods", multiple=True, callback=opt.names,
              help="Table I: proj-d,ref-d (default both); Table II: one (default ref-d).")
@click.option("--rows", multiple=True, callback=opt.names,
              help="Only these rows, e.g. liao-ref-d or 1,2-conv (default all).")
@opt.seeds_option
@opt.budgets_option
def command(dataset: str, table: str, preset: str, config_file: Path | None, overrides: tuple[str, ...],
            input_methods: list[str] | None, rows: list[str] | None, out: Path | None, cache: Path | None,
            progress: bool, data_root: Path | None, dry_run: bool, as_json: bool, seeds: int,
            budgets: tuple[float, ...]) -> None:
    """Train (or reuse) and evaluate the msdpn variants of the paper's Table I or II."""

    from msdpn_bench.experiments import ablation as a
    from msdpn_bench.experiments import registry

    experiment = a.ablation_for(table, input_methods, rows)  # bad rows fail before any data is prepared
    handle = opt.dataset(dataset, data_root)
    cfg = opt.run_config(preset, config_file, overrides, handle)
    out = out or opt.default_out(handle, preset)
    if dry_run:
        ctx = registry.context(cfg, handle, out, cache=cache, seeds=seeds, budgets=budgets)
        opt.echo_plan(registry.dry_run(experiment, ctx), as_json)
        return
    result = a.ablation(cfg, handle, table, out, input_methods=input_methods, rows=rows, cache=cache,
                        progress=progress, echo=opt.echo_err, seeds=seeds, budgets=budgets)
    click.echo(result.to_json() if as_json else result.to_markdown(), nl=False)
    opt.echo_err(f"wrote {', '.join(str(out / name) for name in a.outputs(table))}")
