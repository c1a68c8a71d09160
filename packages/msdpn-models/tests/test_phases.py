"""The ONNX form of the un-pool convolution (blocks/phases.py), run by onnxruntime."""

from __future__ import annotations

import collections
import io
import warnings

import pytest
import torch
import torch.nn.functional as F
from msdpn_models.blocks import UpProjCat, unpool, unpool_conv, unpool_conv_bn
from torch import nn

ort = pytest.importorskip("onnxruntime")
onnx = pytest.importorskip("onnx")

#: (x, skip) shapes: the export's (no crop), then others, cropping both axes or one
SHAPES = [
    ((1, 3, 4, 5), (1, 4, 8, 10)),
    ((2, 3, 5, 6), (2, 4, 9, 11)),
    ((1, 3, 3, 4), (1, 4, 6, 7)),
]


def exported(module: nn.Module, *inputs: torch.Tensor) -> bytes:
    names = [f"in{i}" for i in range(len(inputs))]
    buffer = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the legacy exporter's deprecation notice
        torch.onnx.export(
            module.eval(),
            inputs,
            buffer,
            dynamo=False,
            opset_version=17,
            input_names=names,
            dynamic_axes={n: {0: "b", 2: "h", 3: "w"} for n in names},
        )
    return buffer.getvalue()


def run(onnx_file: bytes, *inputs: torch.Tensor) -> torch.Tensor:
    session = ort.InferenceSession(onnx_file, providers=["CPUExecutionProvider"])
    feed = {f"in{i}": t.numpy() for i, t in enumerate(inputs)}
    return torch.from_numpy(session.run(None, feed)[0])


class UnpoolConvBN(nn.Module):
    """``unpool_conv_bn`` cropped to the second input's size (k x k, BN optional, ReLU)."""

    def __init__(self, k: int, bn: bool) -> None:
        super().__init__()
        torch.manual_seed(k)
        self.conv = nn.Conv2d(3, 4, k, 1, k // 2, bias=False)
        self.bn = nn.BatchNorm2d(4) if bn else None
        if self.bn is not None:
            with torch.no_grad():  # statistics away from the identity
                self.bn.running_mean.uniform_(-0.3, 0.3)
                self.bn.running_var.uniform_(0.5, 1.5)
                self.bn.weight.uniform_(0.5, 1.5)
                self.bn.bias.uniform_(-0.3, 0.3)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        return unpool_conv_bn(x, self.conv, self.bn, (skip.shape[2], skip.shape[3]), relu=True)

    def reference(self, x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        out = self.conv(unpool(x, size))
        return F.relu(out if self.bn is None else self.bn(out))


@pytest.mark.parametrize("k", [3, 5])
@pytest.mark.parametrize("bn", [False, True])
def test_exported_unpool_conv_bn_equals_the_layers_at_other_sizes(k: int, bn: bool) -> None:
    module = UnpoolConvBN(k, bn).eval()
    first = [torch.randn(s) for s in SHAPES[0]]
    onnx_file = exported(module, *first)
    for x_shape, skip_shape in SHAPES:
        x, skip = torch.randn(x_shape), torch.zeros(skip_shape)
        with torch.no_grad():
            want = module.reference(x, skip_shape[2:])
        assert torch.allclose(run(onnx_file, x, skip), want, atol=1e-5), (x_shape, skip_shape)


def test_exported_unpool_conv_without_bias_or_relu() -> None:
    weight = torch.randn(4, 3, 5, 5)

    class Heads(nn.Module):  # as cheng-cspn's heads: a weight, cropped to the input's size
        def forward(self, x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
            return unpool_conv(x, weight, (like.shape[2], like.shape[3]))

    onnx_file = exported(Heads(), *[torch.randn(s) for s in SHAPES[0]])
    x = torch.randn(SHAPES[1][0])
    want = F.conv2d(unpool(x, SHAPES[1][1][2:]), weight, padding=2)
    assert torch.allclose(run(onnx_file, x, torch.zeros(SHAPES[1][1])), want, atol=1e-5)


def test_exported_upproj_cat_is_phase_convolutions_and_nothing_between() -> None:
    torch.manual_seed(0)
    block = UpProjCat(8, 4).eval()
    x, skip = torch.randn(1, 8, 4, 5), torch.randn(1, 4, 7, 9)
    onnx_file = exported(block, x, skip)
    graph = onnx.load_from_string(onnx_file).graph
    ops = collections.Counter(node.op_type for node in graph.node)
    # four phase convolutions per un-pooled branch, BN folded and each pad in its Conv
    assert ops["Conv"] == 2 * 4 + 2 and ops["DepthToSpace"] == 2 and ops["Slice"] == 2
    assert not {"Pad", "BatchNormalization", "ConvTranspose"} & set(ops)
    modes = [
        a.s
        for n in graph.node
        if n.op_type == "DepthToSpace"
        for a in n.attribute
        if a.name == "mode"
    ]
    assert modes == [b"DCR", b"DCR"]
    with torch.no_grad():
        want = block(x, skip)
    assert torch.allclose(run(onnx_file, x, skip), want, atol=1e-5)
