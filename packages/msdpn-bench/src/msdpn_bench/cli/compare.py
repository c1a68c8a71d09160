"""``msdpn-bench compare``: Table III, every model x input method."""

from __future__ import annotations

from pathlib import Path

import click

from msdpn_bench.cli.options import (
    default_out,
    echo_err,
    experiment_options,
    names,
    open_dataset_timed,
    run_config,
)


@click.command("compare")
@experiment_options("results/<dataset>-<preset>")
@click.option("--models", multiple=True, callback=names, help="Models, comma-separated or repeated.")
@click.option("--input-methods", multiple=True, callback=names, help="Input methods, comma-separated or repeated.")
def command(dataset: str, preset: str, config_file: Path | None, overrides: tuple[str, ...],
            models: list[str] | None, input_methods: list[str] | None, out: Path | None,
            cache: Path | None, no_progress: bool, data_root: Path | None) -> None:
    """Train (or reuse) every model x input method, evaluate, write the paper's Table III."""
    from msdpn_core.inputs import INPUT_METHODS

    from msdpn_bench.config import ConfigError
    from msdpn_bench.experiments.compare import OUTPUTS, compare

    for method in input_methods or []:
        if method not in INPUT_METHODS:
            raise ConfigError(f"--input-methods: {method!r} is not one of {', '.join(INPUT_METHODS)}")
    cfg = run_config(preset, config_file, overrides)
    out = out or default_out(dataset, preset)
    handle, prepare_s = open_dataset_timed(dataset, data_root)
    table = compare(cfg, handle, out, models=models, input_methods=input_methods, cache=cache,
                    progress=not no_progress, echo=echo_err, prepare_s=prepare_s)
    click.echo(table.to_markdown(), nl=False)
    echo_err(f"wrote {', '.join(str(out / name) for name in OUTPUTS)}")
