"""An ONNX file written by ``msdpn-bench export``, run with onnxruntime, called like the model.

``OnnxModel(path)(rgb, depth, sparse=proj_d)`` takes and returns what the PyTorch model does
(``(B, 3, H, W)`` float32 in [0, 1], ``(B, 1, H, W)`` metres; returns ``(B, 1, H, W)`` metres),
so a :class:`~msdpn_bench.predict.Predictor` runs either. The file's ``metadata_props["msdpn"]``
(:func:`msdpn_bench.export.prepare`) says what rendering its input needs: the input method, the
size and crop of the view it was trained on, and the depth range its output is clamped to.
onnxruntime is an optional dependency (``pip install msdpn-bench[export]``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from msdpn_core.errors import MsdpnError

#: Metadata keys rendering an input needs; an export without them is refused.
RENDER_KEYS = ("model", "input_method", "inputs", "size", "crop", "depth_range")


class OnnxModelError(MsdpnError, ValueError):
    """An ONNX file that is missing, unreadable or not an ``msdpn-bench export`` of a model."""


def onnx_session(path: str | Path, device: str | torch.device = "cpu", threads: int | None = None) -> Any:
    """An ``onnxruntime.InferenceSession`` of ``path``: on the CPU, or on CUDA (``"cuda"``; with
    ``"auto"`` where onnxruntime has the CUDA provider), with ``threads`` intra-op threads
    (default: as many as eager PyTorch uses)."""
    try:
        import onnxruntime as ort
    except ImportError:
        raise OnnxModelError(f"{path}: running an ONNX file needs onnxruntime: "
                             "pip install 'msdpn-bench[export]' (or onnxruntime-gpu)") from None
    available = ort.get_available_providers()
    kind = torch.device(device).type if str(device) != "auto" else "auto"
    providers = ["CPUExecutionProvider"]
    if kind in ("cuda", "auto") and "CUDAExecutionProvider" in available:
        providers.insert(0, "CUDAExecutionProvider")
    elif kind == "cuda":
        raise OnnxModelError(f"{path}: device cuda, but this onnxruntime has no CUDA provider "
                             f"(it has {', '.join(available)}): pip install onnxruntime-gpu")
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads or torch.get_num_threads()
    options.inter_op_num_threads = 1
    # idle threads sleep instead of spinning: a stream reads, renders and writes in threads of
    # its own beside the model, on the same cores
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        return ort.InferenceSession(str(path), options, providers=providers)
    except Exception as exc:  # onnxruntime's own errors (Fail, InvalidProtobuf, ...) share no base
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise OnnxModelError(f"{path}: onnxruntime cannot load it ({first})") from None


class OnnxModel:
    """An exported model on onnxruntime.

    Args:
        path: the ``.onnx`` file.
        device: ``"cpu"``, ``"cuda"`` or ``"auto"`` (:func:`onnx_session`).

    Attributes:
        meta: the export's metadata (model, input method, inputs, size, crop, depth range, ...).
        inputs: the graph's input names, in order (``rgb``, then ``depth`` and ``sparse`` as the
            model takes them).
    """

    def __init__(self, path: str | Path, device: str | torch.device = "cpu") -> None:
        path = Path(path)
        if not path.is_file():
            raise OnnxModelError(f"{path}: no such ONNX file")
        self.path = path
        self.session = onnx_session(path, device)
        text = self.session.get_modelmeta().custom_metadata_map.get("msdpn")
        if text is None:
            raise OnnxModelError(f"{path}: not written by msdpn-bench export (no 'msdpn' metadata); "
                                 f"export the checkpoint with msdpn-bench export --format onnx")
        self.meta: dict[str, Any] = json.loads(text)
        missing = [k for k in RENDER_KEYS if k not in self.meta]
        if missing:
            raise OnnxModelError(f"{path}: its metadata lacks {', '.join(missing)}, which rendering its "
                                 f"input needs (an older msdpn-bench export): export the checkpoint again")
        self.inputs = tuple(i.name for i in self.session.get_inputs())

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor | None = None,
                sparse: torch.Tensor | None = None) -> torch.Tensor:
        """``(B, 1, H, W)`` metres from ``rgb`` ``(B, 3, H, W)`` in [0, 1], ``depth`` and
        ``sparse`` ``(B, 1, H, W)`` metres (each passed when the graph takes it)."""
        given = {"rgb": rgb, "depth": depth, "sparse": sparse}
        feed = {}
        for name in self.inputs:
            tensor = given.get(name)
            if tensor is None:
                raise OnnxModelError(f"{self.path}: the graph takes {name!r}, which was not given")
            feed[name] = np.ascontiguousarray(tensor.detach().cpu().numpy(), dtype=np.float32)
        return torch.from_numpy(self.session.run(None, feed)[0])

    __call__ = forward

    def __repr__(self) -> str:
        return f"OnnxModel({str(self.path)!r}, inputs={self.inputs})"
