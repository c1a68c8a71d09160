"""onnxruntime against PyTorch eager for every built-in model: 228x304, batch 1, CPU.

Each model is exported as ``msdpn-bench export --format onnx`` exports it
(``msdpn_bench/export.py``): the TorchScript-based exporter (``dynamo=False``), opset 17,
positional inputs ``rgb`` and ``depth`` (each model's default input method), output
``prediction``, batch, height and width dynamic, constants folded. onnxruntime runs the file on
its CPU execution provider with 2 intra-op threads and thread spinning off; eager runs
``model(rgb, depth)`` under ``inference_mode`` with torch's threads.

The two alternate: eager runs (timed by hand) before every timed onnxruntime round, so both
see the same load. ``extra_info``: ``onnx_ms`` and ``eager_ms`` (best of the rounds),
``onnx_to_eager`` (their ratio; at most 1 is the target: ONNX no slower than eager) and
``max_abs_diff_m`` (at most 1e-4 m, asserted).

Measure with::

    pytest packages/msdpn-models/benchmarks/bench_onnx.py --benchmark-enable

In the ordinary suite each model is exported and run once at 64x80: a smoke test.
"""

from __future__ import annotations

import io
import time
import warnings

import pytest
import torch
from msdpn_models.architectures import BUILTIN_MODELS
from torch import nn

ort = pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")

SIZE, SMOKE_SIZE = (228, 304), (64, 80)
OPSET = 17
THREADS = 2
TOLERANCE = 1e-4  # metres
BUILDERS = {name: builder for name, builder, _ in BUILTIN_MODELS}


class Positional(nn.Module):
    """The model as the exported graph sees it: ``(rgb, depth)`` or ``(rgb,)`` in, depth out."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model
        self.eval()  # the exporter restores the wrapper's mode, recursively, afterwards

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.model(*inputs)


def export(model: nn.Module, inputs: tuple[torch.Tensor, ...], names: list[str]) -> bytes:
    """The ONNX file msdpn-bench's exporter writes for ``model`` (metadata left out)."""
    buffer = io.BytesIO()
    dynamic = {0: "batch", 2: "height", 3: "width"}
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the legacy exporter's deprecation and tracer notes
        torch.onnx.export(
            Positional(model), inputs, buffer, dynamo=False, opset_version=OPSET,
            input_names=names, output_names=["prediction"],
            dynamic_axes={n: dynamic for n in (*names, "prediction")},
        )  # fmt: skip
    return buffer.getvalue()


def session(onnx_file: bytes) -> ort.InferenceSession:
    options = ort.SessionOptions()
    options.intra_op_num_threads = THREADS
    options.inter_op_num_threads = 1
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return ort.InferenceSession(onnx_file, options, providers=["CPUExecutionProvider"])


@pytest.mark.parametrize("name", list(BUILDERS))
def test_onnx_against_eager(benchmark, name: str) -> None:  # type: ignore[no-untyped-def]
    size = SIZE if benchmark.enabled else SMOKE_SIZE
    gen = torch.Generator().manual_seed(0)
    model = BUILDERS[name]().eval()
    names = ["rgb"] if model.input_method == "rgb" else ["rgb", "depth"]
    # as msdpn-bench's example inputs: rgb in [0, 1], depths in [0.5, 10.5) metres
    inputs = tuple(
        torch.rand(1, 3, *size, generator=gen) if n == "rgb"
        else 0.5 + 10 * torch.rand(1, 1, *size, generator=gen)
        for n in names
    )  # fmt: skip
    runner = session(export(model, inputs, names))
    feed = {n: t.numpy() for n, t in zip(names, inputs, strict=True)}
    eager_s: list[float] = []

    def eager() -> None:
        start = time.perf_counter()
        with torch.inference_mode():
            model(*inputs)
        eager_s.append(time.perf_counter() - start)

    got = benchmark.pedantic(
        lambda: runner.run(None, feed)[0], setup=eager, rounds=5, warmup_rounds=1
    )
    with torch.inference_mode():
        want = model(*inputs)
    diff = float((torch.from_numpy(got) - want).abs().max())
    assert tuple(got.shape) == (1, 1, *size) and diff <= TOLERANCE, diff
    if benchmark.enabled:
        onnx_s, eager_best = benchmark.stats.stats.min, min(eager_s)
        benchmark.extra_info.update(
            onnx_ms=round(onnx_s * 1e3, 1), eager_ms=round(eager_best * 1e3, 1),
            onnx_to_eager=round(onnx_s / eager_best, 3), max_abs_diff_m=diff,
            onnx_threads=THREADS, torch_threads=torch.get_num_threads(),
            onnxruntime=ort.__version__, opset=OPSET,
        )  # fmt: skip
