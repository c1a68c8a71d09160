"""msdpn-bench export --quantize int8: a static INT8 ONNX file calibrated on a store's training
frames, its calibration in the metadata, its RMSE against fp32 on the test split printed; predict
runs it like any export."""

from __future__ import annotations

import json
from pathlib import Path

import onnx
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main

pytestmark = pytest.mark.usefixtures("one_thread")


def test_int8_export_records_its_calibration(int8_export: tuple[Path, str], tiny_store: Path) -> None:
    out, stdout = int8_export
    proto = onnx.load(str(out))
    ops = {n.op_type for n in proto.graph.node}
    assert ops & {"QuantizeLinear", "QLinearConv"}, ops  # quantized, in either format
    meta = json.loads({p.key: p.value for p in proto.metadata_props}["msdpn"])
    q = meta["quantization"]
    assert q["type"] == "int8" and q["method"] == "static" and q["weights"].startswith("int8, per channel")
    assert q["calibration"] == {"store": str(tiny_store), "split": "train", "frames": 4, "method": "minmax"}
    # the format and activation type are the fastest of the candidates timed here
    times = q["chosen_by"]["ms"]
    assert set(times) == {"fp32", "QDQ-uint8", "QDQ-int8", "QOperator-uint8"}
    assert times[f"{q['format']}-{q['activations']}"] == min(v for k, v in times.items() if k != "fp32")
    # what rendering an input needs is there as in any export, and the graph stays dynamic
    assert meta["size"] == [48, 64] and meta["input_method"] == "ref-d"
    dims = proto.graph.input[0].type.tensor_type.shape.dim
    assert [dims[k].dim_param for k in (0, 2, 3)] == ["batch", "height", "width"]
    # export says how it was chosen and what the test split thinks of it
    assert "int8: " in stdout and "calibrated on 4 train frames" in stdout
    assert "test split, 8 frames: RMSE fp32" in stdout and "int8 against fp32" in stdout


def test_predict_runs_an_int8_file(int8_export: tuple[Path, str], tiny_store: Path, tmp_path: Path) -> None:
    out, _ = int8_export
    res = CliRunner().invoke(main, ["predict", "--onnx", str(out), "--store", str(tiny_store), "--frames", "8:12",
                                    "--out", str(tmp_path / "depth"), "--no-progress"])
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "depth" / "summary.json").read_text())
    assert summary["frames_written"] == 4 and summary["model"]["precision"] == "int8"


def test_quantize_options_that_do_not_go_together(checkpoint: Path, tiny_store: Path, tmp_path: Path,
                                                  one_line_error) -> None:  # noqa: ANN001
    base = ["export", "--checkpoint", str(checkpoint), "--out", str(tmp_path / "m")]
    runner = CliRunner()
    one_line_error(runner.invoke(main, [*base, "--format", "torchscript", "--quantize", "int8",
                                        "--calibrate", str(tiny_store)]), "writes ONNX")
    one_line_error(runner.invoke(main, [*base, "--format", "onnx", "--quantize", "int8"]), "needs --calibrate")
    one_line_error(runner.invoke(main, [*base, "--format", "onnx", "--quantize", "int4",
                                        "--calibrate", str(tiny_store)]), "use one of int8")
    one_line_error(runner.invoke(main, [*base, "--format", "onnx", "--calibrate", str(tiny_store)]),
                   "are for --quantize int8")
    assert not (tmp_path / "m").exists()
