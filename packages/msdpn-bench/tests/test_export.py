"""msdpn-bench export: ONNX (run with onnxruntime) and TorchScript files of a trained checkpoint
agree with PyTorch at other batch sizes and image sizes than the export's."""

from __future__ import annotations

import json
from pathlib import Path

import msdpn_models
import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from click.testing import CliRunner
from msdpn_bench.checkpoint import load_checkpoint, restore
from msdpn_bench.cli import main
from msdpn_bench.export import _sparse_mode, example_inputs
from msdpn_bench.testing import untrained_checkpoint
from msdpn_models import hookimpl
from msdpn_models.registry import PluginSource, default_registry

pytestmark = pytest.mark.usefixtures("one_thread")


def _reference(checkpoint: Path, inputs: tuple[torch.Tensor, ...]) -> np.ndarray:
    model = restore(checkpoint).model
    with torch.no_grad():
        return model(*inputs).numpy()


SHAPES = ((2, (40, 56)), (1, (48, 64)), (3, (33, 47)))


def test_onnx_has_dynamic_axes_and_matches_pytorch(checkpoint: Path, tmp_path: Path) -> None:
    out = tmp_path / "model.onnx"
    res = CliRunner().invoke(main, ["export", "--checkpoint", str(checkpoint), "--format", "onnx", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "inputs rgb, depth" in res.stdout and "max |onnx - torch|" in res.stdout
    proto = onnx.load(str(out))
    onnx.checker.check_model(proto)
    assert [i.name for i in proto.graph.input] == ["rgb", "depth"]
    for value in (*proto.graph.input, *proto.graph.output):
        dims = value.type.tensor_type.shape.dim
        assert [dims[k].dim_param for k in (0, 2, 3)] == ["batch", "height", "width"], value.name
    meta = json.loads({p.key: p.value for p in proto.metadata_props}["msdpn"])
    assert meta["model"] == "example-unet" and meta["input_method"] == "ref-d" and meta["units"] == "metres"
    # what rendering an input needs (msdpn-bench predict --onnx): the training view and depth range
    assert meta["size"] == [48, 64] and meta["crop"] is None
    assert meta["depth_range"] == list(load_checkpoint(checkpoint).meta["depth_range"])
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    for batch, size in SHAPES:
        inputs = example_inputs(("rgb", "depth"), batch, size, seed=batch)
        got = session.run(None, {"rgb": inputs[0].numpy(), "depth": inputs[1].numpy()})[0]
        expected = _reference(checkpoint, inputs)
        assert got.shape == (batch, 1, *size)
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated:DeprecationWarning")
def test_torchscript_matches_pytorch(checkpoint: Path, tmp_path: Path) -> None:
    out = tmp_path / "model.pt"
    res = CliRunner().invoke(main, ["export", "--checkpoint", str(checkpoint), "--format", "torchscript",
                                    "--out", str(out)])
    assert res.exit_code == 0, res.output
    extra = {"msdpn.json": ""}
    scripted = torch.jit.load(str(out), _extra_files=extra)
    assert json.loads(extra["msdpn.json"])["inputs"] == ["rgb", "depth"]
    for batch, size in SHAPES:
        inputs = example_inputs(("rgb", "depth"), batch, size, seed=batch)
        with torch.no_grad():
            got = scripted(*inputs).numpy()
        np.testing.assert_allclose(got, _reference(checkpoint, inputs), rtol=1e-5, atol=1e-5)


def test_sparse_is_an_input_only_where_the_model_reads_it() -> None:
    # msdpn takes sparse= (through **extra) but never reads it; cheng-cspn re-imposes it
    msdpn = msdpn_models.create_model("msdpn", input_method="ref-d", stages=1)
    assert _sparse_mode(msdpn, "ref-d", (32, 32)) == "none"
    cspn = msdpn_models.create_model("cheng-cspn", input_method="ref-d")
    assert _sparse_mode(cspn, "ref-d", (32, 32)) == "input"
    assert _sparse_mode(cspn, "proj-d", (32, 32)) == "depth"  # evaluation passes proj-d twice


class _SizeFrozen(torch.nn.Module):
    """ref-d plus a learnt 1x1 conv, doubled on wide images: a branch a trace freezes."""

    def __init__(self, input_method: str = "ref-d") -> None:
        super().__init__()
        self.conv = torch.nn.Conv2d(4, 1, 1)

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        out = depth + self.conv(torch.cat([rgb, depth], 1))
        return out * 2 if rgb.shape[-1] > 64 else out


class _FrozenPlugin:
    @hookimpl
    def msdpn_register_models(self, registry) -> None:  # type: ignore[no-untyped-def]
        registry.add("size-frozen", _SizeFrozen, msdpn_models.ModelCard(
            name="size-frozen", paper="none", summary="a test model", input_methods=("ref-d",),
            defaults={"input_method": "ref-d"}))


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_an_export_that_does_not_generalise_is_refused(tmp_path: Path, fmt: str) -> None:
    default_registry().register_plugin(_FrozenPlugin(), PluginSource("frozen = test", "test-frozen", "0"))
    # the previous export, which the refused one must leave as it was
    out = tmp_path / "out" / "frozen.model"
    out.parent.mkdir()
    out.write_bytes(b"the previous, good export")
    try:
        ckpt = untrained_checkpoint(tmp_path / "frozen.safetensors", model="size-frozen", input_method="ref-d",
                                    size=(48, 64), depth_range=None)
        res = CliRunner().invoke(main, ["export", "--checkpoint", str(ckpt), "--format", fmt, "--out", str(out)])
    finally:
        msdpn_models.reload_plugins()
    assert res.exit_code == 1 and len(res.stderr.strip().splitlines()) == 1
    assert f"{out}: not written" in res.stderr and "differs from PyTorch" in res.stderr and "2x3x80x96" in res.stderr
    assert out.read_bytes() == b"the previous, good export" and list(out.parent.iterdir()) == [out]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frozen.safetensors", "out"]


def test_bad_input_is_one_line(checkpoint: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(main, ["export", "--checkpoint", str(checkpoint), "--format", "onnx", "--out", str(tmp_path)])
    assert res.exit_code == 1 and res.stderr.strip().startswith("error: ") and "is a folder" in res.stderr
    res = runner.invoke(main, ["export", "--checkpoint", str(tmp_path / "none.safetensors"), "--format", "onnx",
                               "--out", str(tmp_path / "m.onnx")])
    assert res.exit_code == 1 and "no such checkpoint" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    res = runner.invoke(main, ["export", "--checkpoint", str(checkpoint), "--format", "tflite", "--out", "m"])
    assert res.exit_code == 2 and "tflite" in res.output
