"""``msdpn-bench export``: a checkpoint as ONNX or TorchScript, checked against PyTorch; with
``--quantize int8``, a static INT8 ONNX file calibrated on a store."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("export")
@click.option("--checkpoint", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="A checkpoint written by msdpn-bench train.")
@click.option("--format", "fmt", type=click.Choice(["onnx", "torchscript"]), required=True)
@click.option("--out", required=True, type=click.Path(path_type=Path), help="The file to write.")
@click.option("--quantize", default=None, metavar="int8",
              help="With --format onnx: quantize statically to int8 (needs --calibrate).")
@click.option("--calibrate", type=click.Path(path_type=Path), default=None, metavar="STORE",
              help="The store whose training frames calibrate the int8 ranges (its test split is scored).")
@click.option("--calibrate-frames", type=click.IntRange(min=1), default=None, metavar="N",
              help="Training frames to calibrate on (default 32).")
def command(checkpoint: Path, fmt: str, out: Path, quantize: str | None, calibrate: Path | None,
            calibrate_frames: int | None) -> None:
    """ONNX or TorchScript with dynamic batch, height and width; checked against PyTorch."""
    from msdpn_bench.export import export

    result = export(checkpoint, fmt, out, quantize=quantize, calibrate=calibrate, calibrate_frames=calibrate_frames)
    shape = "x".join(map(str, result.check_shape))
    click.echo(f"wrote {result.path} (inputs {', '.join(result.inputs)}; output prediction in metres); "
               f"max |{fmt} - torch| = {result.max_abs_diff:.2e} m on a {shape} check input"
               + (" (the fp32 graph)" if result.quantized else ""))
    if result.quantized:
        click.echo(quantized_lines(result.quantized))


def quantized_lines(q: dict) -> str:
    """What an INT8 export says: how it was chosen and calibrated, and its RMSE against fp32's."""
    times = q["chosen_by"]["ms"]
    cal = q["calibration"]
    lines = [f"int8: {q['format']}, {q['activations']} activations, {q['weights']} weights; the fastest here of "
             + ", ".join(f"{k} {v:.1f} ms" for k, v in times.items() if k != "fp32")
             + f" (fp32 {times['fp32']:.1f} ms); calibrated on {cal['frames']} {cal['split']} frames of "
             f"{cal['store']} ({cal['method']})"]
    t = q["test"]
    if t["frames"]:
        change = t["rmse_change"]
        lines.append(f"{t['split']} split, {t['frames']} frames: RMSE fp32 {t['rmse_fp32']:.4g} {t['units']}, "
                     f"int8 {t['rmse_int8']:.4g} {t['units']}"
                     + (f" ({change:+.2%})" if change is not None else "")
                     + f"; int8 against fp32 {t['rmse_between']:.4g} {t['units']}")
    else:
        lines.append(f"{cal['store']} has no {t['split']} split: the int8 RMSE is not measured")
    return "\n".join(lines)
