"""Static INT8 quantization of an ONNX export, calibrated on a store's training frames.

``msdpn-bench export --format onnx --quantize int8 --calibrate STORE`` (docs/predict-export.md):

- **Calibration** runs the fp32 graph on ``frames`` of the store's training split, rendered as
  ``predict`` renders a robot's frame (:func:`msdpn_bench.run_views.render_spec` of the model's
  own configuration, without augmentation, every beam kept), and records each tensor's range
  (``MinMax``).
- **Pre-processing**: onnxruntime's ``quant_pre_process`` (ONNX shape inference, BatchNorm
  folded into the convolutions, constants folded). Its symbolic shape inference cannot bound
  the dynamic size through the un-pooling's ``DepthToSpace`` and is skipped; the graph stays
  dynamic in batch, height and width.
- **Only the convolutions** are quantized (their inputs, weights and outputs): the adds, the
  input's normalisation and the output's ``ref-d +`` residual and clamp stay float. Quantizing
  every operator, onnxruntime's default, puts the depth itself on a uint8 grid of the depth
  range's 256th (4 cm over 10 m): measured on an untrained 2-stage MSDPN at 48x64, its depth was
  125 mm RMS from fp32's that way, 0.4 mm with the convolutions alone.
- **Weights** are int8 per output channel. Without VNNI (``avx512_vnni``, ``avx_vnni``) their
  range is reduced to 7 bits (``reduce_range``): AVX2's ``vpmaddubsw`` adds two u8 x s8 products
  into a saturating int16, which full-range weights can overflow.
- **The format and the activations' type** (``QDQ`` or ``QOperator``, uint8 or int8) are chosen by
  measurement on this CPU: each candidate is timed on a calibration frame, interleaved with the
  others, and the fastest is kept (:data:`CANDIDATES`; the times go into the metadata).

The file's metadata (``metadata_props["msdpn"]``) gains ``quantization``: the type, format,
activation and weight types, the calibration (store, split, frames, method) and the candidates'
times; ``msdpn-bench predict --onnx`` reads the rest of it as for any export.
"""

from __future__ import annotations

import contextlib
import json
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from msdpn_core.errors import MsdpnError
from msdpn_data.render import DropoutConfig

from msdpn_bench.config import RunConfig

#: The one type ``--quantize`` takes.
TYPES = ("int8",)
#: Training frames calibrated on by default.
DEFAULT_FRAMES = 32
#: The calibration method: each tensor's range over the calibration frames.
METHOD = "minmax"
#: (format, activation type) pairs timed on this CPU; the fastest is kept.
CANDIDATES = (("QDQ", "uint8"), ("QDQ", "int8"), ("QOperator", "uint8"))
#: Timed runs of each candidate, interleaved with the others (the best is compared).
ROUNDS = 3


class QuantizeError(MsdpnError, ValueError):
    """A quantization that cannot be made: a bad option, a store without training frames."""


@dataclass(frozen=True)
class Quantized:
    """What :func:`quantize` wrote.

    Attributes:
        data: the INT8 file's bytes, with the ``msdpn`` metadata.
        meta: that metadata's ``quantization`` entry.
    """

    data: bytes
    meta: dict[str, Any]


def vnni() -> bool:
    """Whether this CPU has a VNNI instruction set (``avx512_vnni``, ``avx_vnni``), as Linux lists
    its flags; False where it cannot be told."""
    from msdpn_bench.speed import cpu_flags

    return bool({"avx512_vnni", "avx_vnni", "amx_int8"} & set(cpu_flags()))


def calibration_feeds(cfg: RunConfig, store: str | Path, names: tuple[str, ...], frames: int,
                      split: str = "train") -> list[dict[str, np.ndarray]]:
    """The graph's inputs for ``frames`` frames of ``store``'s ``split``, evenly spaced, rendered
    with the model's own render spec as ``predict`` renders (no augmentation, every beam kept).

    Returns a list of ``{name: (1, C, H, W) float32}`` feeds (``rgb`` in [0, 1], depths in metres).
    """
    from msdpn_data.views import DepthView

    from msdpn_bench.run_models import model_inputs
    from msdpn_bench.run_views import render_spec

    if frames < 1:
        raise QuantizeError(f"--calibrate-frames {frames}: calibrate on at least one frame")
    handle, owned = _opened(store)
    try:
        view = DepthView(handle, split=split, spec=render_spec(cfg, train=False, dropout=DropoutConfig(seed=cfg.seed)),
                         include_flagged=cfg.data.include_flagged)
        if len(view) == 0:
            raise QuantizeError(f"{store}: no {split} frames to calibrate on")
        picks = np.unique(np.linspace(0, len(view) - 1, min(frames, len(view))).round().astype(int))
        feeds = []
        for i in picks:
            batch = {k: v[None] for k, v in view[int(i)].items() if isinstance(v, torch.Tensor)}
            (rgb, depth), kwargs, _ = model_inputs(batch, cfg.input_method, torch.device("cpu"), sparse=True)
            given = {"rgb": rgb, "depth": depth, "sparse": kwargs["sparse"]}
            feeds.append({n: given[n].numpy().astype(np.float32) for n in names})
    finally:
        if owned:
            handle.close()
    return feeds


def _opened(store: Any) -> tuple[Any, bool]:
    """The dataset handle of ``store`` (a path, a name or a handle) and whether it was opened
    here (and is to be closed here)."""
    from msdpn_data.catalog import open_dataset
    from msdpn_data.handle import DatasetHandle

    return open_dataset(store), not isinstance(store, DatasetHandle)


def quantize(fp32: bytes, feeds: list[dict[str, np.ndarray]], calibration: dict[str, Any],
             threads: int | None = None) -> Quantized:
    """The INT8 form of the fp32 ONNX file ``fp32`` (module docstring), calibrated on ``feeds``.

    Args:
        fp32: an ``msdpn-bench export`` ONNX file's bytes (its ``msdpn`` metadata is kept).
        feeds: the calibration inputs (:func:`calibration_feeds`).
        calibration: what the metadata records about them (store, split, frames).
        threads: onnxruntime's intra-op threads while timing (default: torch's).
    """
    import onnx
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    types = {"uint8": QuantType.QUInt8, "int8": QuantType.QInt8}
    reduce = not vnni()
    with tempfile.TemporaryDirectory(prefix="msdpn-quantize-") as tmp:
        folder = Path(tmp)
        (folder / "fp32.onnx").write_bytes(fp32)
        with _quiet():
            quant_pre_process(str(folder / "fp32.onnx"), str(folder / "pre.onnx"), skip_symbolic_shape=True)
        files = {}
        for fmt, act in CANDIDATES:
            path = files[(fmt, act)] = folder / f"{fmt}-{act}.onnx"
            with _quiet():  # the range cache: the graph is calibrated once for every candidate
                quantize_static(str(folder / "pre.onnx"), str(path), _Reader(feeds), quant_format=QuantFormat[fmt],
                                op_types_to_quantize=["Conv"], per_channel=True, reduce_range=reduce,
                                activation_type=types[act],
                                weight_type=QuantType.QInt8, calibrate_method=CalibrationMethod.MinMax,
                                calibration_cache_path=str(folder / "ranges.json"))
        times = time_files({"fp32": folder / "fp32.onnx", **{f"{f}-{a}": p for (f, a), p in files.items()}},
                           feeds[0], threads)
        best = min(CANDIDATES, key=lambda c: times[f"{c[0]}-{c[1]}"])
        proto = onnx.load(str(files[best]))
    meta = {"type": "int8", "method": "static", "format": best[0], "activations": best[1], "operators": ["Conv"],
            "weights": "int8, per channel" + (", 7-bit range (no VNNI)" if reduce else ""),
            "calibration": {**calibration, "method": METHOD},
            "chosen_by": {"ms": {k: round(v * 1e3, 2) for k, v in times.items()},
                          "rule": "the fastest candidate on this CPU, each timed interleaved (best of "
                                  f"{ROUNDS})"}}
    props = {p.key: p for p in proto.metadata_props}
    entry = props.get("msdpn") or proto.metadata_props.add()
    entry.key, entry.value = "msdpn", json.dumps({**json.loads(entry.value or "{}"), "quantization": meta})
    return Quantized(proto.SerializeToString(), meta)


def time_files(files: dict[str, Path], feed: dict[str, np.ndarray], threads: int | None = None,
               rounds: int = ROUNDS) -> dict[str, float]:
    """Seconds of one run of each ONNX file on ``feed``: the best of ``rounds``, the files
    taking turns so that each sees the same load (each warmed up by one untimed run)."""
    from msdpn_bench.predict.onnx_runtime import onnx_session

    sessions = {k: onnx_session(p, threads=threads) for k, p in files.items()}
    for s in sessions.values():
        s.run(None, feed)
    best = dict.fromkeys(sessions, float("inf"))
    for _ in range(rounds):
        for k, s in sessions.items():
            start = time.perf_counter()
            s.run(None, feed)
            best[k] = min(best[k], time.perf_counter() - start)
    return best


class _Reader:
    """onnxruntime's calibration data reader over a list of feeds."""

    def __init__(self, feeds: list[dict[str, np.ndarray]]) -> None:
        self._it = iter(feeds)

    def get_next(self) -> dict[str, np.ndarray] | None:
        return next(self._it, None)


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """onnxruntime's quantization tools log every node they cannot bound or fuse: at warning
    level for a graph with dynamic sizes, which is what an export is."""
    import logging
    import warnings

    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        root.setLevel(level)


def test_split_rmse(fp32: Path, int8: Path, cfg: RunConfig, store: str | Path,
                    depth_range: tuple[float, float] | None, split: str = "test") -> dict[str, Any]:
    """The RMSE (in the store's depth units) of the fp32 and the INT8 files on ``store``'s
    ``split``, rendered as evaluation renders it (``msdpn-bench evaluate``), and the INT8's
    relative to the fp32's: ``{"split", "frames", "units", "rmse_fp32", "rmse_int8",
    "rmse_change", "rmse_between"}``; ``rmse_between`` is the RMSE of the INT8 depth against the
    fp32 depth over the same pixels. ``frames`` is 0 (and the RMSEs ``None``) for a store without
    that split."""
    from msdpn_bench.run_views import view as run_view

    handle, owned = _opened(store)
    try:
        frames = run_view(cfg, handle, split, train=False)
        if len(frames) == 0:
            return {"split": split, "frames": 0, "units": handle.depth_units, "rmse_fp32": None,
                    "rmse_int8": None, "rmse_change": None, "rmse_between": None}
        scores = paired_rmse({"fp32": fp32, "int8": int8}, frames, cfg.input_method, handle.depth_units, depth_range)
    finally:
        if owned:
            handle.close()
    a, b = scores["fp32"], scores["int8"]
    return {"split": split, "frames": scores["frames"], "units": scores["units"], "rmse_fp32": round(a, 6),
            "rmse_int8": round(b, 6), "rmse_change": round(b / a - 1, 6) if a > 0 else None,
            "rmse_between": round(scores["between"], 6)}


def paired_rmse(files: dict[str, Path], frames: Any, input_method: str, units: str,
                depth_range: tuple[float, float] | None) -> dict[str, Any]:
    """Each ONNX file's RMSE over ``frames`` (a view), and ``between``: the RMSE of the second
    file's depth against the first's over the ground truth's pixels; in ``units``."""
    from msdpn_bench.metrics import MetricAccumulator
    from msdpn_bench.predict.onnx_runtime import OnnxModel
    from msdpn_bench.run_models import clamp_depth, model_inputs

    models = {k: OnnxModel(p) for k, p in files.items()}
    accs = {k: MetricAccumulator(units) for k in (*files, "between")}
    for i in range(len(frames)):
        batch = {k: v[None] for k, v in frames[i].items() if isinstance(v, torch.Tensor)}
        args, kwargs, targets = model_inputs(batch, input_method, torch.device("cpu"), sparse=True)
        preds = [clamp_depth(m(*args, **kwargs), depth_range) for m in models.values()]
        for k, pred in zip(files, preds, strict=True):
            accs[k].update(pred, targets["gt"], targets["mask"])
        accs["between"].update(preds[1], preds[0], targets["mask"] & (targets["gt"] > 0))
    out: dict[str, Any] = {k: acc.result().rmse for k, acc in accs.items()}
    return out | {"frames": len(frames), "units": units}
