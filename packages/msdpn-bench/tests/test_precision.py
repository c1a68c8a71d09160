"""``predict --precision``: auto chooses the fastest variant by measurement on the first frames
(the timings forced here), never one whose depth disagrees with fp32's; bf16 is refused where
the CPU lacks it; what a run chose is in its summary."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.predict import precision
from msdpn_bench.speed import cpu_bf16_instructions
from msdpn_bench.testing import untrained_checkpoint

pytestmark = pytest.mark.usefixtures("one_thread")


def forced(monkeypatch: pytest.MonkeyPatch, seconds: dict[str, float]) -> list[str]:
    """Make :func:`precision.measure` report ``seconds`` per variant (each still runs, so its
    depth is compared); returns the order the variants were run in."""
    order: list[str] = []

    def measure(name: str, run):  # noqa: ANN001, ANN202
        order.append(name)
        return run(), seconds[name]

    monkeypatch.setattr(precision, "measure", measure)
    return order


def predict_store(tmp: Path, store: Path, *args: str) -> dict:
    res = CliRunner().invoke(main, ["predict", *args, "--store", str(store), "--frames", "8:16",
                                    "--out", str(tmp / "depth"), "--no-progress"])
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp / "depth" / "summary.json").read_text())
    assert summary["frames_written"] == 8
    return summary | {"stderr": res.stderr}


@pytest.mark.parametrize(("times", "chosen"), [({"fp32": 0.2, "int8": 0.1}, "int8"),
                                               ({"fp32": 0.1, "int8": 0.2}, "fp32")])
def test_auto_takes_the_fastest_variant_measured(int8_export: tuple[Path, str], tiny_store: Path, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch, times: dict, chosen: str) -> None:
    order = forced(monkeypatch, times)
    summary = predict_store(tmp_path, tiny_store, "--onnx", str(int8_export[0]))  # auto: the default for many frames
    choice = summary["model"]["precision_choice"]
    assert summary["model"]["precision"] == chosen == choice["chosen"]
    assert choice["times_ms"] == {k: v * 1e3 for k, v in times.items()}
    assert choice["agrees"] == {"fp32": True, "int8": True} and choice["difference"]["fp32"] == 0
    # one warm-up frame and TRIAL_FRAMES timed ones, every variant on each, the order turning
    assert len(order) == 2 * (precision.TRIAL_FRAMES + 1) and order[:4] == ["fp32", "int8", "int8", "fp32"]
    assert f"precision auto: {chosen} " in summary["stderr"]  # the choice and the times, logged
    expected = {"int8": "onnxruntime", "fp32": "pytorch"}[chosen]
    assert summary["model"]["backend"] == expected


def test_auto_never_takes_a_variant_that_disagrees(int8_export: tuple[Path, str], tiny_store: Path,
                                                   tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the int8 file's fp32 reference is the checkpoint its metadata names: name other weights
    other = untrained_checkpoint(tmp_path / "other.safetensors", model="example-unet", input_method="ref-d",
                                 size=(48, 64), seed=7)
    proto = onnx.load(str(int8_export[0]))
    entry = next(p for p in proto.metadata_props if p.key == "msdpn")
    entry.value = json.dumps(json.loads(entry.value) | {"checkpoint": str(other)})
    onnx.save(proto, str(tmp_path / "model.int8.onnx"))
    forced(monkeypatch, {"fp32": 1.0, "int8": 0.01})  # int8 a hundred times faster, and wrong
    summary = predict_store(tmp_path, tiny_store, "--onnx", str(tmp_path / "model.int8.onnx"), "--precision", "auto")
    choice = summary["model"]["precision_choice"]
    assert choice["chosen"] == "fp32" and choice["agrees"]["int8"] is False
    assert choice["difference"]["int8"] > precision.TOLERANCE
    assert "left out" in summary["stderr"]


def test_auto_with_one_variant_says_why(checkpoint: Path, tiny_store: Path, tmp_path: Path) -> None:
    if cpu_bf16_instructions():
        pytest.skip("this CPU has bf16: a checkpoint gives two variants")
    summary = predict_store(tmp_path, tiny_store, "--checkpoint", str(checkpoint))
    assert summary["model"]["precision"] == "fp32" and summary["model"]["precision_choice"] is None
    assert "precision auto: fp32 (pytorch), the only variant here (no bf16: this CPU" in summary["stderr"]
    split = summary["frame_ms"]  # a frame's time: the model's and the rest
    assert split["period"] > 0 and split["model"] > 0
    assert split["rest"] == pytest.approx(split["period"] - split["model"], abs=1e-2)


def test_bf16_where_the_cpu_has_it(checkpoint: Path, tiny_store: Path, tmp_path: Path, one_line_error) -> None:  # noqa: ANN001
    args = ["predict", "--checkpoint", str(checkpoint), "--precision", "bf16", "--store", str(tiny_store),
            "--frame", "8", "--out", str(tmp_path / "one")]
    res = CliRunner().invoke(main, args)
    if not cpu_bf16_instructions():
        one_line_error(res, "--precision bf16", "no AVX512_BF16 or AMX")
        return
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "one" / "prediction.json").read_text())


def test_precisions_a_file_cannot_run_are_refused(int8_export: tuple[Path, str], tiny_store: Path, tmp_path: Path,
                                                  checkpoint: Path, one_line_error) -> None:  # noqa: ANN001
    base = ["predict", "--store", str(tiny_store), "--frame", "8", "--out", str(tmp_path / "x")]
    runner = CliRunner()
    one_line_error(runner.invoke(main, [*base, "--onnx", str(int8_export[0]), "--precision", "fp32"]),
                   "an int8 ONNX file runs as int8")
    one_line_error(runner.invoke(main, [*base, "--checkpoint", str(checkpoint), "--precision", "int8"]),
                   "--quantize int8")


def test_difference_is_relative_rms() -> None:
    ref = np.full((4, 4), 2.0, np.float32)
    assert precision.difference(ref, ref) == 0
    assert precision.difference(ref * 1.01, ref) == pytest.approx(0.01, rel=1e-5)
