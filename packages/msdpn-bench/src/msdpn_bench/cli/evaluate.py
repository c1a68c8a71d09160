"""``msdpn-bench evaluate``: a checkpoint's metrics, overall and per sequence."""

from __future__ import annotations

from pathlib import Path

import click

from msdpn_bench.cli import options as opt


@click.command("evaluate")
@opt.dataset_option
@click.option("--checkpoint", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="A checkpoint written by msdpn-bench train.")
@click.option("--split", default=None, help="Split to evaluate (default: the run's, test).")
@click.option("--per-image", is_flag=True, help="Average per-image metrics instead of pooling all pixels.")
@click.option("--batch-size", type=int, default=None, help="Evaluation batch size.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@click.option("--metrics", "extras", default=None, metavar="LIST",
              help="Add metric groups: bands (RMSE and REL by rows' distance from the laser's row), "
                   "edges (iBims-1's depth-boundary errors), kitti-dc (the KITTI depth completion "
                   "benchmark's RMSE, MAE, iRMSE, iMAE); e.g. bands,edges.")
@click.option("--device", default="auto", show_default=True)
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Draw RMSE and delta1 per sequence as a PNG (default on NCLT, whose sequences are its "
                   "dates, like the paper's Fig. 6: <checkpoint folder>/<split>-per-date.png).")
@opt.progress_option
@opt.data_root_option
def command(dataset: str, checkpoint: Path, split: str | None, per_image: bool, batch_size: int | None,
            as_json: bool, extras: str | None, device: str, plot: Path | None, progress: bool,
            data_root: Path | None) -> None:
    """RMSE, REL and delta1-3 of a checkpoint, overall and per sequence; units stated (and, with
    --metrics, the error by distance from the laser's row and at depth boundaries)."""

    from msdpn_bench.evaluate import evaluate
    from msdpn_bench.protocols import NCLT, protocol_for
    from msdpn_bench.report.plots import plot_per_sequence

    handle = opt.dataset(dataset, data_root)
    asked = (*protocol_for(handle.name).metrics, *(m.strip() for m in (extras or "").split(",") if m.strip()))
    result = evaluate(checkpoint, handle, split=split, mode="images" if per_image else "pixels",
                      batch_size=batch_size, device=device, progress=progress, metrics=tuple(dict.fromkeys(asked)))
    click.echo(result.to_json() if as_json else result.to_text(), nl=False)
    if plot is None and protocol_for(handle.name) is NCLT:
        plot = checkpoint.parent / f"{result.split}-per-date.png"
    if plot is not None:
        plot_per_sequence({f"{result.model} {result.input_method}": result}, plot,
                          title=f"{handle.name} [{result.split}], {result.overall.mode} mode")
        click.echo(f"wrote {plot}", err=True)
