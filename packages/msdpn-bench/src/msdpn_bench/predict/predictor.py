"""The predictor: a trained model and the renderer of its input, on one frame or a stream."""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from msdpn_core.calibration import Rig
from msdpn_data.render import DropoutConfig, FrameRenderer
from torch import nn

from msdpn_bench.config import RunConfig
from msdpn_bench.predict.frames import DepthFrame, PredictError, RigFrame, Sample
from msdpn_bench.predict.onnx_runtime import OnnxModel
from msdpn_bench.predict.pipeline import ahead
from msdpn_bench.predict.precision import Chooser, precision_of
from msdpn_bench.run_models import accepts_sparse, clamp_depth, model_inputs
from msdpn_bench.run_views import render_spec

#: Frames :meth:`Predictor.predict_stream` renders ahead of the model.
RENDER_AHEAD = 2
#: Rigs whose renderer a :class:`Predictor` keeps (a robot has one; a store one per sequence).
RENDERERS_KEPT = 8


@dataclass
class Predictor:
    """A model in eval mode and the configuration that renders its input.

    Attributes:
        model: the network (an ``nn.Module``, or an :class:`~msdpn_bench.predict.onnx_runtime.OnnxModel`:
            called the same way).
        config: size, crop and seed of the view (the checkpoint's, the ONNX file's metadata, or
            built for ``--weights``).
        source: the checkpoint, weights or ONNX file.
        depth_range: metres, what predictions are clamped to (the training dataset's; ``None``:
            unknown, clamped at 0 only; :func:`~msdpn_bench.run_models.clamp_depth`).
        device: where the model's inputs are made and an eager model runs (an ONNX model's
            inputs are made on the CPU; onnxruntime's provider decides where it runs).
        trained_size: ``(H, W)`` the model was trained (or exported) at, where known; the
            config's size differs from it when ``--size`` asked for another.
        autocast: the eager model runs under autocast to this dtype (``torch.bfloat16``), or
            not (``None``).
        chooser: with ``--precision auto``, the trial that times every variant on the first
            frames (:class:`~msdpn_bench.predict.precision.Chooser`); the predictor then
            becomes the chosen variant, and ``choice`` holds the trial's report.
    """

    model: nn.Module | OnnxModel
    config: RunConfig
    source: str
    depth_range: tuple[float, float] | None = None
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
    trained_size: tuple[int, int] | None = None
    autocast: torch.dtype | None = None
    chooser: Chooser | None = None
    choice: dict[str, Any] | None = None
    _renderers: dict[Any, FrameRenderer] = field(default_factory=dict, init=False, repr=False)

    @property
    def input_method(self) -> str:
        """``"rgb"``, ``"proj-d"`` or ``"ref-d"``."""
        return self.config.input_method

    @property
    def backend(self) -> str:
        """``"onnxruntime"`` or ``"pytorch"``."""
        return "onnxruntime" if isinstance(self.model, OnnxModel) else "pytorch"

    @property
    def precision(self) -> str:
        """``"fp32"``, ``"bf16"`` or ``"int8"``: what the model computes in
        (:mod:`~msdpn_bench.predict.precision`); ``"auto"`` until its trial has chosen."""
        return "auto" if self.chooser is not None else precision_of(self.model, self.autocast)

    @property
    def runs_on(self) -> str:
        """Where the model runs: the torch device, or onnxruntime's execution provider."""
        if isinstance(self.model, OnnxModel):
            return self.model.session.get_providers()[0]
        return str(self.device)

    def renderer(self, rig: Rig | Any, where: Path | str, name: str = "") -> FrameRenderer:
        """A renderer of ``rig``'s frames (anything with ``camera``, ``laser_to_camera`` and
        ``gravity``) for this model: its size, crop and input method, every beam kept."""
        spec = render_spec(self.config, train=False, dropout=DropoutConfig(seed=self.config.seed))
        return FrameRenderer(rig.camera, rig.laser_to_camera, rig.gravity, spec, where=where, name=name)

    def render_frame(self, frame: RigFrame) -> Sample:
        """``frame`` rendered for this model (its rig's renderer is made once and kept)."""
        rig = frame.rig
        cam = rig.camera
        h, w = frame.rgb.shape[:2]
        if frame.rgb.ndim != 3 or frame.rgb.shape[2] != 3 or frame.rgb.dtype != np.uint8:
            raise PredictError(f"{frame.name or 'frame'}: expected (H, W, 3) uint8 RGB, got "
                               f"{frame.rgb.dtype} {frame.rgb.shape}")
        if (w, h) != (cam.width, cam.height):
            raise PredictError(f"{frame.name or 'frame'}: image is {w}x{h} but the rig's camera is "
                               f"{cam.width}x{cam.height}")
        key = (cam, np.asarray(rig.laser_to_camera.matrix).tobytes(), np.asarray(rig.gravity, np.float64).tobytes())
        renderer = self._renderers.get(key)
        if renderer is None:
            if len(self._renderers) >= RENDERERS_KEPT:
                self._renderers.pop(next(iter(self._renderers)))
            renderer = self._renderers[key] = self.renderer(rig, frame.name or "frame")
        gt = frame.gt if frame.gt is not None else np.zeros((h, w), np.float32)
        sample = renderer.render(frame.rgb, gt, frame.scan, index=frame.index,
                                 meta={"index": frame.index, "stamp": frame.stamp})
        has_gt = frame.gt is not None and bool(np.any(sample["gt"].numpy() > 0))
        return Sample(sample, renderer.camera, has_gt, frame.name)

    @torch.inference_mode()
    def predict_sample(self, sample: dict[str, Any]) -> np.ndarray:
        """``(h, w)`` float32 metres, clamped to :attr:`depth_range`: the model on one rendered
        sample (a renderer's or a view's dict of tensors, unbatched), run on :attr:`device`
        (during ``auto``'s trial, fp32's depth)."""
        if self.chooser is not None:
            depth, chosen = self.chooser.observe(sample)
            if chosen is not None:
                self.model, self.source, self.device, self.autocast = (chosen.model, chosen.source, chosen.device,
                                                                       chosen.autocast)
                self.choice, self.chooser = self.chooser.report, None
            return depth
        batch = {k: v[None] for k, v in sample.items() if isinstance(v, torch.Tensor)}
        args, kwargs, _ = model_inputs(batch, self.input_method, self.device, sparse=accepts_sparse(self.model))
        with torch.autocast(self.device.type, dtype=self.autocast or torch.float32, enabled=self.autocast is not None):
            pred = clamp_depth(self.model(*args, **kwargs).float(), self.depth_range)
        return pred[0, 0].cpu().numpy()

    def predict_frame(self, frame: RigFrame) -> DepthFrame:
        """The depth of one frame (what single-frame ``predict`` and a live node call)."""
        t0 = time.perf_counter()
        sample = self.render_frame(frame)
        t1 = time.perf_counter()
        depth = self.predict_sample(sample.sample)
        return DepthFrame(frame, depth, sample.camera,
                          {"read": 0.0, "render": t1 - t0, "model": time.perf_counter() - t1}, sample)

    def predict_stream(self, frames: Iterable[RigFrame]) -> Iterator[DepthFrame]:
        """The depth of each frame, in order. A thread takes frame i+1 from ``frames`` and
        renders it while the model runs frame i (:data:`RENDER_AHEAD` frames at most), so
        memory stays flat however long ``frames`` is; an error of either is raised here."""
        def render(item: tuple[RigFrame, float]) -> tuple[RigFrame, Sample, dict[str, float]]:
            frame, read_s = item
            t0 = time.perf_counter()
            sample = self.render_frame(frame)
            return frame, sample, {"read": read_s, "render": time.perf_counter() - t0}

        for frame, sample, timings in ahead(_timed(frames), render, RENDER_AHEAD, "msdpn-render"):
            t0 = time.perf_counter()
            depth = self.predict_sample(sample.sample)
            timings["model"] = time.perf_counter() - t0
            yield DepthFrame(frame, depth, sample.camera, timings, sample)


def _timed(frames: Iterable[RigFrame]) -> Iterator[tuple[RigFrame, float]]:
    """Each frame and the seconds taking it from ``frames`` took (reading a bag or a store)."""
    it = iter(frames)
    try:
        while True:
            t0 = time.perf_counter()
            try:
                frame = next(it)
            except StopIteration:
                return
            yield frame, time.perf_counter() - t0
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()
