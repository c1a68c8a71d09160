"""``msdpn-bench export``: a checkpoint as ONNX or TorchScript, checked against PyTorch."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("export")
@click.option("--checkpoint", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="A checkpoint written by msdpn-bench train.")
@click.option("--format", "fmt", type=click.Choice(["onnx", "torchscript"]), required=True)
@click.option("--out", required=True, type=click.Path(path_type=Path), help="The file to write.")
def command(checkpoint: Path, fmt: str, out: Path) -> None:
    """ONNX or TorchScript with dynamic batch, height and width; checked against PyTorch."""
    from msdpn_bench.export import export

    result = export(checkpoint, fmt, out)
    shape = "x".join(map(str, result.check_shape))
    click.echo(f"wrote {result.path} (inputs {', '.join(result.inputs)}; output prediction in metres); "
               f"max |{fmt} - torch| = {result.max_abs_diff:.2e} m on a {shape} check input")
