"""``msdpn-bench evaluate``: a checkpoint's metrics, overall and per sequence."""

from __future__ import annotations

from pathlib import Path

import click

from msdpn_bench.cli.options import data_root_option, dataset_option


@click.command("evaluate")
@dataset_option
@click.option("--checkpoint", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="A checkpoint written by msdpn-bench train.")
@click.option("--split", default=None, help="Split to evaluate (default: the run's, test).")
@click.option("--per-image", is_flag=True, help="Average per-image metrics instead of pooling all pixels.")
@click.option("--batch-size", type=int, default=None, help="Evaluation batch size.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@click.option("--device", default="auto", show_default=True)
@data_root_option
def command(dataset: str, checkpoint: Path, split: str | None, per_image: bool,
            batch_size: int | None, as_json: bool, device: str, data_root: Path | None) -> None:
    """RMSE, REL and delta1-3 of a checkpoint, overall and per sequence; units stated."""
    from msdpn_bench.evaluate import evaluate

    result = evaluate(checkpoint, dataset, split=split, mode="images" if per_image else "pixels",
                      batch_size=batch_size, data_root=data_root, device=device, progress=not as_json)
    click.echo(result.to_json() if as_json else result.to_text(), nl=False)
