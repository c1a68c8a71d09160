"""Export a trained checkpoint to ONNX or TorchScript for deployment (docs/predict-export.md).

The exported graph takes the tensors the model takes in evaluation, by position:
``rgb`` ``(B, 3, H, W)`` float32 in [0, 1]; ``depth`` ``(B, 1, H, W)`` float32 metres (the proj-d
or ref-d image; absent for rgb models); and ``sparse`` ``(B, 1, H, W)`` metres (the projected
hits) only when the model uses it and it differs from ``depth`` (e.g. cheng-cspn with ref-d).
It returns ``prediction`` ``(B, 1, H, W)`` float32 metres, clamped to the valid depth range of the
training data as every msdpn-bench output is (:func:`~msdpn_bench.run_models.clamp_depth`; the range
is in the metadata). Batch, height and width are dynamic in
both formats. ONNX uses the TorchScript-based exporter (``dynamo=False``, no onnxscript needed)
at opset :data:`OPSET`; both files carry a JSON description in ONNX ``metadata_props["msdpn"]``
or the TorchScript extra file ``msdpn.json``: the model, its input method and inputs, the units,
and everything rendering an input needs: the ``size`` and ``crop`` of the view the model was
trained on and the ``depth_range`` its output is clamped to
(``msdpn-bench predict --onnx`` renders from these alone, :mod:`msdpn_bench.predict.onnx_runtime`).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import io
import json
import tempfile
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from msdpn_core.atomic import atomic_write
from msdpn_core.errors import MsdpnError
from torch import nn

from msdpn_bench.checkpoint import restore
from msdpn_bench.predict.onnx_runtime import onnx_session
from msdpn_bench.run_models import accepts_sparse, clamp_depth

FORMATS = ("onnx", "torchscript")
OPSET = 17
#: Metres: the largest difference from PyTorch an export may show on the check input.
TOLERANCE = 1e-3
#: The dynamic axes of every input and of the output.
DYNAMIC = {0: "batch", 2: "height", 3: "width"}


class ExportError(MsdpnError, ValueError):
    """A format, file or model that cannot be exported."""


class Exported(nn.Module):
    """The model as the exported graph sees it: positional tensors in, depth out.

    Args:
        model: the network (put in eval mode).
        input_method: its input method.
        sparse: ``"none"`` (do not pass ``sparse=``), ``"depth"`` (pass the depth input, as
            evaluation does for proj-d, where the two are the same image) or ``"input"`` (a
            third input).
        depth_range: metres, what the output is clamped to (``None``: at 0 only).
    """

    def __init__(self, model: nn.Module, input_method: str, sparse: str,
                 depth_range: tuple[float, float] | None = None) -> None:
        super().__init__()
        self.model = model
        self.input_method = input_method
        self.sparse = sparse
        self.depth_range = depth_range
        self.eval()

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        rgb = inputs[0]
        depth = None if self.input_method == "rgb" else inputs[1]
        extra = {}
        if self.sparse == "depth":
            extra["sparse"] = depth
        elif self.sparse == "input":
            extra["sparse"] = inputs[-1]
        return clamp_depth(self.model(rgb, depth, **extra), self.depth_range)


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export` wrote and how far the file's output is from PyTorch's.

    Attributes:
        path: the file.
        inputs: the graph's input names, in order.
        max_abs_diff: metres, on a check input of ``check_shape`` (other batch and size than
            the export's); of the fp32 graph, for an INT8 file.
        quantized: for an INT8 file, its metadata's ``quantization`` entry with ``test``, the
            RMSE of the fp32 and INT8 graphs on the calibration store's test split
            (:func:`msdpn_bench.quantize.test_split_rmse`).
    """

    path: Path
    inputs: tuple[str, ...]
    max_abs_diff: float
    check_shape: tuple[int, int, int, int]
    quantized: dict[str, Any] | None = None


def example_inputs(names: tuple[str, ...], batch: int, size: tuple[int, int], seed: int = 0) -> tuple[torch.Tensor, ...]:
    """Random inputs: rgb in [0, 1], depths in [0.5, 10.5) metres."""
    g = torch.Generator().manual_seed(seed)
    h, w = size
    return tuple(torch.rand(batch, 3, h, w, generator=g) if n == "rgb"
                 else 0.5 + 10 * torch.rand(batch, 1, h, w, generator=g) for n in names)


def _sparse_mode(model: nn.Module, input_method: str, size: tuple[int, int]) -> str:
    """How ``sparse`` reaches the model: see :class:`Exported`. A third input is kept only if a
    trace shows the model reads it."""
    if not accepts_sparse(model):
        return "none"
    if input_method == "proj-d":
        return "depth"
    names = ("rgb", "sparse") if input_method == "rgb" else ("rgb", "depth", "sparse")
    with torch.no_grad(), _quiet_tracing():
        traced = torch.jit.trace(Exported(model, input_method, "input"), example_inputs(names, 1, size),
                                 check_trace=False)
    return "input" if list(traced.graph.inputs())[-1].uses() else "none"


@contextlib.contextmanager
def _quiet_tracing() -> Iterator[None]:
    """Hide the tracer's warnings about shape-derived Python values (:func:`export` checks the
    file at another batch and image size instead, which is what they are about) and torch.jit's
    deprecation notices (TorchScript is what the format asks for)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        yield


def prepare(checkpoint: str | Path) -> tuple[Exported, tuple[str, ...], dict[str, Any], tuple[int, int]]:
    """The wrapped model, its input names, the metadata to store and the training size."""
    restored = restore(checkpoint)
    cfg, model, method = restored.config, restored.model, restored.input_method
    size = cfg.size
    mode = _sparse_mode(model, method, size)
    names = ("rgb",) + (() if method == "rgb" else ("depth",)) + (("sparse",) if mode == "input" else ())
    depth_range = restored.depth_range
    crop = cfg.data.crop
    meta = {"model": restored.name, "model_args": restored.meta.get("model_args", {}), "input_method": method,
            "inputs": list(names), "output": "prediction", "units": "metres", "rgb_range": [0, 1],
            "depth_range": list(depth_range) if depth_range else None,
            # what rendering an input needs: the training view's resize (H, W) and its crop
            # ((top, left, height, width) in image pixels, "kitti", "centre" or null) before it
            "size": list(size), "crop": list(crop) if isinstance(crop, tuple) else crop,
            "trained_size": list(size), "checkpoint": str(checkpoint), "epoch": restored.meta.get("epoch")}
    return Exported(model, method, mode, depth_range), names, meta, size


def export(checkpoint: str | Path, fmt: str, out: str | Path, *, quantize: str | None = None,
           calibrate: str | Path | None = None, calibrate_frames: int | None = None) -> ExportResult:
    """Write ``checkpoint``'s model to ``out`` as ``fmt`` (``"onnx"`` or ``"torchscript"``),
    checked against PyTorch on an input of another batch size and image size before it replaces
    ``out`` (the file is written beside it and renamed once the check passes).

    With ``quantize="int8"`` (ONNX only) the checked fp32 graph is quantized statically,
    calibrated on ``calibrate_frames`` training frames of the store ``calibrate``
    (:mod:`msdpn_bench.quantize`), and ``out`` is the INT8 file.

    Raises:
        ExportError: the file's output differs from PyTorch's by more than :data:`TOLERANCE`;
            ``out`` is as it was.
        DiskFullError: the disk filled up; ``out`` is as it was.
    """
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r}; use one of {', '.join(FORMATS)}")
    _check_quantize(fmt, quantize, calibrate, calibrate_frames)
    out = Path(out)
    if out.is_dir():
        raise ExportError(f"{out}: is a folder; --out names the file to write")
    out.parent.mkdir(parents=True, exist_ok=True)
    if quantize is not None:
        return _export_quantized(checkpoint, out, quantize, Path(calibrate), calibrate_frames)  # type: ignore[arg-type]
    wrapped, names, meta, size = prepare(checkpoint)
    example = example_inputs(names, 1, size)
    with torch.no_grad(), _quiet_tracing():
        if fmt == "onnx":
            data = _export_onnx(wrapped, example, names, meta)
        else:
            traced = torch.jit.trace(wrapped, example, check_trace=False)
            buf = io.BytesIO()  # torch.jit.save to a path aborts the process on a full disk
            torch.jit.save(traced, buf, _extra_files={"msdpn.json": json.dumps(meta)})
            data = buf.getvalue()
    h, w = size
    check = example_inputs(names, 2, (h + 32, w + 32), seed=1)
    # a full disk or a failed check leaves the file as it was, and no temporary one
    with atomic_write(out) as tmp:
        tmp.write_bytes(data)
        wrapped.eval()  # the ONNX exporter restores the mode it found; be sure BatchNorm is frozen
        with torch.no_grad():
            expected = wrapped(*check)
        got = run_exported(tmp, fmt, check)
        diff = float((got - expected).abs().max())
        allowed = TOLERANCE if diff <= TOLERANCE else TOLERANCE + 2 * _fp32_rounding(wrapped, check, expected)
        if not diff <= allowed:
            shape = "x".join(map(str, check[0].shape))
            raise ExportError(f"{out}: not written: at {shape} the export differs from PyTorch by up to "
                              f"{diff:.3g} m (more than {allowed:.3g} m, fp32's rounding included): the model's "
                              "forward depends on the input size in a way a trace cannot record")
    return ExportResult(out, names, diff, tuple(check[0].shape))  # type: ignore[arg-type]


def _check_quantize(fmt: str, quantize: str | None, calibrate: str | Path | None, frames: int | None) -> None:
    """Refuse quantization options that do not go together."""
    from msdpn_bench.quantize import TYPES

    if quantize is None:
        if calibrate is not None or frames is not None:
            raise ExportError("--calibrate and --calibrate-frames are for --quantize int8")
        return
    if quantize not in TYPES:
        raise ExportError(f"--quantize {quantize!r}: use one of {', '.join(TYPES)}")
    if fmt != "onnx":
        raise ExportError(f"--quantize {quantize} writes ONNX (--format onnx), not {fmt}")
    if calibrate is None:
        raise ExportError(f"--quantize {quantize} needs --calibrate STORE: the training frames its ranges come from")


def _export_quantized(checkpoint: str | Path, out: Path, kind: str, store: Path, frames: int | None) -> ExportResult:
    """The fp32 ONNX export, checked, then quantized into ``out`` (:func:`export`)."""
    from msdpn_bench import quantize as q

    with tempfile.TemporaryDirectory(prefix="msdpn-export-") as tmp:
        fp32 = export(checkpoint, "onnx", Path(tmp) / "fp32.onnx")
        restored = restore(checkpoint)
        n = frames or q.DEFAULT_FRAMES
        feeds = q.calibration_feeds(restored.config, store, fp32.inputs, n)
        done = q.quantize(fp32.path.read_bytes(), feeds, {"store": str(store), "split": "train", "frames": len(feeds)})
        with atomic_write(out) as part:
            part.write_bytes(done.data)
        test = q.test_split_rmse(fp32.path, out, restored.config, store, restored.depth_range)
    return dataclasses.replace(fp32, path=out, quantized={**done.meta, "test": test})


def _fp32_rounding(wrapped: Exported, inputs: tuple[torch.Tensor, ...], fp32: torch.Tensor) -> float:
    """How far PyTorch's own fp32 output is from the same forward in float64, metres: a
    trained model's depth can move by millimetres with the order of a sum alone, and an exported
    file, whose kernels sum in another order, is allowed as much (twice it, above
    :data:`TOLERANCE`). A trace that recorded the wrong computation is off by far more."""
    reference = copy.deepcopy(wrapped).double().eval()
    with torch.no_grad():
        exact = reference(*(t.double() for t in inputs))
    return float((fp32.double() - exact).abs().max())


def _export_onnx(wrapped: Exported, example: tuple[torch.Tensor, ...], names: tuple[str, ...],
                 meta: dict[str, Any]) -> bytes:
    """The ONNX file's bytes, with ``meta`` as its ``msdpn`` metadata."""
    try:
        import onnx
    except ImportError:
        raise ExportError("ONNX export needs the onnx package: pip install onnx onnxruntime") from None
    buf = io.BytesIO()
    with warnings.catch_warnings():
        # the TorchScript-based exporter is deprecated but needs no onnxscript, and is what we test
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", UserWarning)  # shape inference notes on every node
        torch.onnx.export(wrapped, example, buf, dynamo=False, opset_version=OPSET, input_names=list(names),
                          output_names=["prediction"], dynamic_axes={n: DYNAMIC for n in (*names, "prediction")})
    proto = onnx.load_from_string(buf.getvalue())
    entry = proto.metadata_props.add()
    entry.key, entry.value = "msdpn", json.dumps(meta)
    return proto.SerializeToString()


def run_exported(path: str | Path, fmt: str, inputs: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """Run an exported file (ONNX with onnxruntime on the CPU, TorchScript with torch.jit)."""
    if fmt == "torchscript":
        with torch.no_grad(), _quiet_tracing():
            return torch.jit.load(str(path), map_location="cpu")(*inputs)
    session = onnx_session(path)
    feed = {i.name: t.numpy() for i, t in zip(session.get_inputs(), inputs, strict=True)}
    return torch.from_numpy(session.run(None, feed)[0])
