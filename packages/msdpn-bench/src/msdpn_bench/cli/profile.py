"""``msdpn-bench profile``: params and MACs of registered models (Table III's columns); with
``--speed``, their samples/s on a device (:mod:`msdpn_bench.speed`); with ``--frontier``, the
speed against the accuracy of trained checkpoints' variants (:mod:`msdpn_bench.frontier`)."""

from __future__ import annotations

import json
from pathlib import Path

import click
from msdpn_core.errors import MsdpnError

from msdpn_bench.cli import options as opt


@click.command("profile")
@click.option("--model", "models", multiple=True, callback=opt.names, help="Model(s) to profile (default: all).")
@click.option("--size", "input_size", default="228x304", show_default=True, callback=opt.size, help="Input size HxW.")
@click.option("--input-method", type=opt.INPUT_METHOD, default=None,
              help="Input method (default: proj-d where the model takes it).")
@click.option("--arg", "args", multiple=True, metavar="KEY=VALUE",
              help="A builder argument for every model profiled, e.g. stages=4.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON records instead of a table.")
@click.option("--speed", is_flag=True,
              help="Measure samples/s instead: forward, training step, the step fed by the loader, "
                   "against the device's matmul rate.")
@click.option("--device", default=None, help="With --speed: auto (default), cpu, cuda, cuda:1...")
@click.option("--batch", type=click.IntRange(min=1), default=None,
              help="With --speed: samples per step (default: 20, the paper's).")
@click.option("--iters", type=click.IntRange(min=1), default=None,
              help="With --speed: timed iterations of each figure, after 2 warm-up ones (default: 3).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="With --speed: a training setting, e.g. amp=bf16, compile=true, data.num_workers=8.")
@click.option("--frontier", is_flag=True,
              help="Instead: latency, frames/s through predict and test-split accuracy of each --checkpoint's "
                   "variants (eager fp32, bf16 where the CPU has it, ONNX fp32, ONNX int8) at its training size "
                   "and half; writes frontier.csv, .json and .png into --out.")
@click.option("--checkpoint", "checkpoints", multiple=True, type=click.Path(dir_okay=False, path_type=Path),
              help="With --frontier: a trained checkpoint (repeatable).")
@click.option("--store", default=None, help="With --frontier: the store (path or dataset name): its training "
                                            "frames calibrate int8, its test split is scored.")
@click.option("--frames", type=click.IntRange(min=1), default=None,
              help="With --frontier: score and stream at most N test frames (default: all).")
@click.option("--runs", type=click.IntRange(min=2), default=None,
              help="With --frontier: timed frames per variant for the latency (default 10).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="With --frontier: the folder of the three files (default: frontier).")
def command(models: list[str] | None, input_size: tuple[int, int], input_method: str | None,
            args: tuple[str, ...], as_json: bool, speed: bool, device: str | None, batch: int | None,
            iters: int | None, overrides: tuple[str, ...], frontier: bool, checkpoints: tuple[Path, ...],
            store: str | None, frames: int | None, runs: int | None, out: Path | None) -> None:
    """Params and MACs (the paper's "FLOPs") of registered models; needs no data.

    With --speed, samples/s of each model on a device, with the training loop's settings, on a
    small store written to a temporary folder: a few iterations each, --iters for steadier figures.

    With --frontier, each checkpoint's variants on this machine: latency p50/p95 at batch 1,
    frames/s through predict, RMSE/REL/d1 on --store's test split; the Pareto front drawn.
    """
    frontier_only = [name for name, value in (("--checkpoint", checkpoints), ("--store", store), ("--frames", frames),
                                              ("--runs", runs), ("--out", out)) if value]
    if frontier:
        _frontier(checkpoints, store, frames, runs, out or Path("frontier"), as_json)
        return
    if frontier_only:
        raise MsdpnError(f"{', '.join(frontier_only)}: only with --frontier")
    if speed:
        from msdpn_bench.speed import measure_many, speed_table

        rows = []
        for row in measure_many(models, input_size=input_size, input_method=input_method,
                                args=opt.model_args(args), device=device or "auto", batch=batch or 20,
                                overrides=overrides, iters=iters or 3):
            rows.append(row)
            opt.echo_err(f"{row.model}: {row.train_samples_per_s:.1f} training samples/s")  # stdout: the result
        click.echo(json.dumps([r.as_json() for r in rows], indent=2) if as_json else speed_table(rows), nl=as_json)
        return
    given = [name for name, value in (("--device", device), ("--batch", batch), ("--iters", iters),
                                      ("--set", overrides)) if value]
    if given:
        raise MsdpnError(f"{', '.join(given)}: only with --speed")
    from msdpn_bench.model_cost import profile_many, profile_table

    rows = profile_many(models, input_size, input_method, opt.model_args(args))
    if as_json:
        click.echo(json.dumps([r.as_json() for r in rows], indent=2))
    else:
        click.echo(profile_table(rows), nl=False)


def _frontier(checkpoints: tuple[Path, ...], store: str | None, frames: int | None, runs: int | None, out: Path,
              as_json: bool) -> None:
    from msdpn_bench import frontier

    if not checkpoints or store is None:
        raise MsdpnError("--frontier needs --checkpoint CKPT (one or more) and --store STORE")
    points = frontier.measure(checkpoints, store, frames=frames, runs=runs or frontier.DEFAULT_RUNS, echo=opt.echo_err)
    paths = frontier.write(points, out)
    click.echo(json.dumps([p.as_json() for p in points], indent=2) if as_json else frontier.frontier_table(points),
               nl=as_json)
    opt.echo_err(f"wrote {', '.join(map(str, paths))}")
