"""Which variant of a model predicts: fp32, bf16 or int8, as asked or chosen by measurement.

- ``fp32``: the eager PyTorch model, or an fp32 ONNX export on onnxruntime.
- ``bf16``: the eager model under bf16 autocast, where the device computes bf16 natively (a CPU
  with AVX512_BF16 or AMX, a CUDA GPU with bf16); elsewhere it is refused, since bf16 emulated
  in fp32 instructions is several times slower than fp32 (8.7x measured on an AVX2 EPYC).
- ``int8``: an ONNX file written by ``msdpn-bench export --quantize int8``.
- ``auto`` (the default of ``predict --bag``, ``predict --store --frames`` and ``msdpn-ros``):
  every variant the weights give is run on the first frames, one after another on the same
  frame (their order turning), after one untimed warm-up frame each; the fastest whose depth
  stays within :data:`TOLERANCE` of fp32's on every one of those frames is kept, and the choice,
  the times and the differences are logged (:class:`Chooser`; the variants are made in :mod:`~msdpn_bench.predict.loading`). Those first frames get fp32's
  depth. An INT8 file's fp32 variant is the checkpoint its metadata names (when it is there);
  a checkpoint's are fp32 and, where the device has it, bf16.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
import torch

from msdpn_bench.predict.onnx_runtime import OnnxModel

#: What ``--precision`` takes.
PRECISIONS = ("auto", "fp32", "bf16", "int8")
#: Frames ``auto`` times each variant on, after one untimed warm-up frame.
TRIAL_FRAMES = 3
#: A variant agrees with fp32 when, on every trial frame, the RMS of its depth's difference from
#: fp32's is at most this share of the RMS of fp32's depth.
TOLERANCE = 0.02


class Variant(Protocol):
    """What :class:`Chooser` runs: a :class:`~msdpn_bench.predict.predictor.Predictor`."""

    @property
    def backend(self) -> str: ...

    def predict_sample(self, sample: dict[str, Any]) -> np.ndarray: ...


def precision_of(model: Any, autocast: torch.dtype | None = None) -> str:
    """``"int8"`` for an INT8 ONNX file, ``"bf16"`` under bf16 autocast, else ``"fp32"``."""
    if isinstance(model, OnnxModel):
        return str((model.meta.get("quantization") or {}).get("type", "fp32"))
    return "bf16" if autocast == torch.bfloat16 else "fp32"


def bf16_missing(device: torch.device) -> str | None:
    """Why bf16 cannot run fast on ``device`` (``None``: it can)."""
    if device.type == "cuda":
        return None if torch.cuda.is_bf16_supported(including_emulation=False) else \
            f"{torch.cuda.get_device_name(device)} has no native bf16"
    from msdpn_bench.speed import cpu_bf16_instructions, cpu_name

    if cpu_bf16_instructions():
        return None
    return (f"this CPU ({cpu_name()}) has no AVX512_BF16 or AMX instructions: bf16 would be emulated, "
            "several times slower than fp32")


def measure(name: str, run: Callable[[], np.ndarray]) -> tuple[np.ndarray, float]:
    """``run()`` and its seconds: how :class:`Chooser` times variant ``name`` (a test may
    replace this to force the timings)."""
    start = time.perf_counter()
    depth = run()
    return depth, time.perf_counter() - start


def difference(depth: np.ndarray, reference: np.ndarray) -> float:
    """The RMS of ``depth - reference`` over the RMS of ``reference`` (both ``(h, w)`` metres)."""
    scale = float(np.sqrt(np.mean(np.square(reference, dtype=np.float64))))
    rms = float(np.sqrt(np.mean(np.square(depth.astype(np.float64) - reference))))
    return rms / scale if scale > 0 else (0.0 if rms == 0 else float("inf"))


class Chooser:
    """``auto``'s trial: runs every variant on each of the first frames, then picks one.

    Args:
        candidates: the variants by precision, fp32 among them (the reference).
        frames: frames timed, after one untimed warm-up frame (:data:`TRIAL_FRAMES`).
        tolerance: :data:`TOLERANCE`.
        log: where the choice is said (one line).

    Attributes:
        report: after the choice, ``{"chosen", "backend", "times_ms", "difference", "agrees",
            "frames", "tolerance"}`` (times: each variant's median over the timed frames;
            difference: its largest :func:`difference` from fp32's depth); ``None`` before.
    """

    def __init__(self, candidates: dict[str, Variant], frames: int = TRIAL_FRAMES, tolerance: float = TOLERANCE,
                 log: Callable[[str], None] | None = None) -> None:
        self.candidates = candidates
        self.frames, self.tolerance, self.log = frames, tolerance, log
        self.times: dict[str, list[float]] = {k: [] for k in candidates}
        self.differences: dict[str, list[float]] = {k: [] for k in candidates}
        self.seen = 0
        self.report: dict[str, Any] | None = None

    def observe(self, sample: dict[str, Any]) -> tuple[np.ndarray, Variant | None]:
        """Run every variant on ``sample``; returns fp32's depth, and the chosen variant once
        this was the last trial frame (else ``None``)."""
        names = list(self.candidates)
        turn = self.seen % len(names)
        depths = {}
        for name in names[turn:] + names[:turn]:
            depths[name], seconds = measure(name, lambda c=self.candidates[name]: c.predict_sample(sample))
            if self.seen:
                self.times[name].append(seconds)
        for name in names:
            self.differences[name].append(difference(depths[name], depths["fp32"]))
        self.seen += 1
        return depths["fp32"], (self._choose() if self.seen > self.frames else None)

    def _choose(self) -> Variant:
        median = {k: float(np.median(v)) for k, v in self.times.items()}
        worst = {k: max(v) for k, v in self.differences.items()}
        agrees = {k: worst[k] <= self.tolerance for k in self.candidates}
        chosen = min((k for k in self.candidates if agrees[k]), key=median.__getitem__)
        winner = self.candidates[chosen]
        self.report = {"chosen": chosen, "backend": winner.backend, "frames": self.frames,
                       "times_ms": {k: round(v * 1e3, 2) for k, v in median.items()},
                       "difference": {k: round(v, 5) for k, v in worst.items()}, "agrees": agrees,
                       "tolerance": self.tolerance}
        if self.log is not None:
            self.log(choice_line(self.report))
        return winner


def choice_line(report: dict[str, Any]) -> str:
    """``auto``'s choice in one line: the variant, every variant's time and difference from fp32."""
    parts = []
    for k, ms in sorted(report["times_ms"].items(), key=lambda kv: kv[1]):
        note = "" if k == "fp32" else (f", {report['difference'][k]:.2%} from fp32" +
                                       ("" if report["agrees"][k] else f": beyond {report['tolerance']:.0%}, left out"))
        parts.append(f"{k} {ms:.1f} ms{note}")
    return (f"precision auto: {report['chosen']} ({report['backend']}), the fastest within "
            f"{report['tolerance']:.0%} of fp32's depth; median of {report['frames']} frames: " + "; ".join(parts))
