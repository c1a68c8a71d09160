"""The predictor: a trained model and the renderer of its input, on one frame or a stream."""

from __future__ import annotations

import dataclasses
import json
import pickle
import time
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from msdpn_core.calibration import Rig, read_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import MsdpnError, one_line
from msdpn_core.scan import LaserScan
from msdpn_data.colour import colourise_depth, depth_range
from msdpn_data.files import read_color_image, read_depth_png, read_scan_file
from msdpn_data.handle import DatasetHandle
from msdpn_data.render import DropoutConfig, FrameRenderer
from torch import nn

from msdpn_bench.checkpoint import Checkpoint, load_model_state, restore
from msdpn_bench.config import DataConfig, RunConfig
from msdpn_bench.models import accepts_sparse, card, clamp_depth, create, model_inputs
from msdpn_bench.pictures import scan_overlay, side_by_side, write_rgb_png
from msdpn_bench.predict.onnx_runtime import OnnxModel
from msdpn_bench.predict.pipeline import ahead
from msdpn_bench.profile import default_input_method

#: The files :func:`write_outputs` writes.
OUTPUTS = ("depth_mm.png", "depth_m.npy", "preview.png", "prediction.json")
#: Frames :meth:`Predictor.predict_stream` renders ahead of the model.
RENDER_AHEAD = 2
#: Rigs whose renderer a :class:`Predictor` keeps (a robot has one; a store one per sequence).
RENDERERS_KEPT = 8


class PredictError(MsdpnError, ValueError):
    """An input file (image, scan, ground truth, weights) that cannot be used."""


# ---- a frame in, its depth out ----------------------------------------------------------------

@dataclass(frozen=True)
class RigFrame:
    """One frame to predict, with its own rig.

    Attributes:
        rgb: ``(H0, W0, 3)`` uint8 RGB, of ``rig.camera``'s size.
        scan: the 2D scan taken with it.
        rig: a :class:`~msdpn_core.calibration.Rig` (a robot's rig file, or a bag's
            ``/tf_static`` and CameraInfo), or anything with its ``camera``, ``laser_to_camera``
            and ``gravity``.
        stamp: seconds, the image's time (the outputs carry it).
        frame_id: the image's frame (the outputs carry it).
        index: the frame's number in its source (a store index, an image of a bag).
        name: what the frame is, for messages.
        gt: ``(H0, W0)`` float32 metres, ground truth for the preview (0 = none), or ``None``.
        source: what the source read for the frame, passed through to the writers (a bag's
            image and scan messages).
        stamp_ns: the image's time in integer nanoseconds, where the source has it exactly (a
            ROS header: float seconds keep only about 0.2 us of a stamp near 2020); ``None``:
            ``stamp`` rounded.
    """

    rgb: np.ndarray
    scan: LaserScan
    rig: Rig | Any
    stamp: float = 0.0
    frame_id: str = "camera"
    index: int = 0
    name: str = ""
    gt: np.ndarray | None = None
    source: Any = None
    stamp_ns: int | None = None

    @property
    def nanoseconds(self) -> int:
        """The image's time in integer nanoseconds (what the outputs' headers carry)."""
        return self.stamp_ns if self.stamp_ns is not None else int(round(self.stamp * 1e9))


@dataclass
class DepthFrame:
    """The prediction for one :class:`RigFrame`.

    Attributes:
        frame: the frame it came from.
        depth: ``(h, w)`` float32 metres, clamped to the training depth range, at the model's
            input size.
        camera: the camera of ``depth`` (the rig's after crop and resize).
        timings: seconds this frame spent: ``read`` (taking it from the input iterable),
            ``render`` and ``model``.
        rendered: the rendered sample the model saw (for :func:`preview`).
    """

    frame: RigFrame
    depth: np.ndarray
    camera: PinholeCamera
    timings: dict[str, float]
    rendered: Sample | None = field(default=None, repr=False)


# ---- the model -----------------------------------------------------------------------------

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
            unknown, clamped at 0 only; :func:`~msdpn_bench.models.clamp_depth`).
        device: where the model's inputs are made and an eager model runs (an ONNX model's
            inputs are made on the CPU; onnxruntime's provider decides where it runs).
    """

    model: nn.Module | OnnxModel
    config: RunConfig
    source: str
    depth_range: tuple[float, float] | None = None
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))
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
    def runs_on(self) -> str:
        """Where the model runs: the torch device, or onnxruntime's execution provider."""
        if isinstance(self.model, OnnxModel):
            return self.model.session.get_providers()[0]
        return str(self.device)

    def renderer(self, rig: Rig | Any, where: Path | str, name: str = "") -> FrameRenderer:
        """A renderer of ``rig``'s frames (anything with ``camera``, ``laser_to_camera`` and
        ``gravity``) for this model: its size, crop and input method, every beam kept."""
        cfg = self.config
        return FrameRenderer(rig.camera, rig.laser_to_camera, rig.gravity, input_method=cfg.input_method,
                             size=cfg.size, crop=cfg.data.crop, dropout=DropoutConfig(seed=cfg.seed),
                             seed=cfg.seed, where=where, name=name)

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

    def forward(self, sample: dict[str, Any]) -> np.ndarray:
        """``(h, w)`` float32 metres, clamped: the model on one rendered sample."""
        return predict_depth(self, sample)

    def predict_frame(self, frame: RigFrame) -> DepthFrame:
        """The depth of one frame (what a live node calls for each image-scan pair)."""
        t0 = time.perf_counter()
        sample = self.render_frame(frame)
        t1 = time.perf_counter()
        depth = self.forward(sample.sample)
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
            depth = self.forward(sample.sample)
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


def resolve_device(device: str | torch.device) -> torch.device:
    """``"auto"``: CUDA when available, else the CPU; otherwise ``device`` as given."""
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        return torch.device(device)
    except (RuntimeError, TypeError):
        raise PredictError(f"unknown device {device!r}; use cpu, cuda, cuda:N or auto") from None


def load_predictor(checkpoint: str | Path | None = None, onnx: str | Path | None = None, *,
                   device: str | torch.device = "cpu", size: tuple[int, int] | None = None) -> Predictor:
    """The :class:`Predictor` of an ``msdpn-bench train`` checkpoint, or of an ONNX file written
    by ``msdpn-bench export`` (run with onnxruntime): exactly one of the two.

    Args:
        checkpoint: a ``.safetensors`` checkpoint.
        onnx: an exported ``.onnx`` file; its metadata gives the model's input method, size,
            crop and depth range.
        device: ``"cpu"``, ``"cuda"`` (``"cuda:N"``) or ``"auto"``.
        size: render at ``(H, W)`` instead of the training size.
    """
    if (checkpoint is None) == (onnx is None):
        raise PredictError("pass either --checkpoint or --onnx (one of them)")
    dev = resolve_device(device)
    if checkpoint is not None:
        predictor = predictor_from_checkpoint(checkpoint, size)
        predictor.model.to(dev)
        predictor.device = dev
        return predictor
    model = OnnxModel(onnx, device)  # "auto": where onnxruntime has CUDA, whatever torch has
    meta = model.meta
    crop = tuple(meta["crop"]) if isinstance(meta["crop"], list) else meta["crop"]
    cfg = RunConfig(model=meta["model"], input_method=meta["input_method"],
                    model_args={meta["model"]: dict(meta.get("model_args") or {})},
                    data=DataConfig(size=tuple(size or meta["size"]), crop=crop))
    rng = meta.get("depth_range")
    return Predictor(model, cfg, str(onnx), (float(rng[0]), float(rng[1])) if rng else None)


def predictor_from_checkpoint(path: str | Path, size: tuple[int, int] | None = None) -> Predictor:
    """The model of an ``msdpn-bench train`` checkpoint, rendering at its training size (or ``size``)."""
    restored = restore(path)
    cfg = restored.config
    if size is not None:
        cfg = cfg.replace(data=dataclasses.replace(cfg.data, size=tuple(size)))
    return Predictor(restored.model, cfg, str(path), restored.depth_range)


def predictor_from_weights(name: str, weights: str | Path, input_method: str | None,
                           size: tuple[int, int] | None, model_args: dict[str, Any] | None = None,
                           default_size: tuple[int, int] | None = None) -> Predictor:
    """A registered model filled from a state dict file (``.safetensors``, or a ``.pt``/``.pth``
    read with ``torch.load(weights_only=True)``); renders at ``size`` or ``default_size``.

    ``input_method`` defaults to the model's (proj-d where it takes it).
    """
    from safetensors import SafetensorError, safe_open

    card(name)  # an unknown model fails before any file is read
    input_method = input_method or default_input_method(name)
    weights = Path(weights)
    if not weights.is_file():
        raise PredictError(f"{weights}: no such weights file")
    try:
        if weights.suffix == ".safetensors":
            with safe_open(str(weights), framework="pt") as fh:
                if "msdpn" in (fh.metadata() or {}):
                    raise PredictError(f"{weights}: an msdpn-bench checkpoint; pass it with --checkpoint")
                state = {k: fh.get_tensor(k) for k in fh.keys()}
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # notes on the pickle protocol
                state = torch.load(weights, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        raise PredictError(f"{weights}: refused: it pickles objects other than tensors, and loading "
                           "those could run code; save a state dict of tensors") from None
    except (SafetensorError, OSError, RuntimeError, ValueError, EOFError) as exc:
        if isinstance(exc, MsdpnError):
            raise
        raise PredictError(f"{weights}: not a state dict file ({one_line(exc)})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise PredictError(f"{weights}: expected a state dict (names -> tensors)")
    model = create(name, input_method, model_args)
    load_model_state(model, Checkpoint({"model": name}, state), weights,
                     built={"model": name, "model_args": dict(model_args or {}), "input_method": input_method})
    cfg = RunConfig(model=name, input_method=input_method, model_args={name: dict(model_args or {})},
                    data=DataConfig(size=tuple(size or default_size or (228, 304))))
    return Predictor(model.eval(), cfg, str(weights))


# ---- frames --------------------------------------------------------------------------------

@dataclass
class Sample:
    """One rendered frame and the camera it is rendered in.

    Attributes:
        sample: the view's dict of tensors (``rgb`` ``(3, H, W)`` uint8, ``depth``, ``proj_d``, ``gt``...).
        camera: the sample's intrinsics (after crop and resize).
        has_gt: whether ``gt`` holds ground truth (store frames, ``--gt``).
        name: what the frame is, for messages and ``prediction.json``.
    """

    sample: dict[str, Any]
    camera: PinholeCamera
    has_gt: bool
    name: str


def sample_from_store(predictor: Predictor, dataset: DatasetHandle, frame: int) -> Sample:
    """Frame ``frame`` (a store index, as ``msdpn-data info`` counts) of a store."""
    store = dataset.store
    _check_frame(store, dataset.path, frame)
    item = store[frame]
    info = store.sequences[item.sequence]
    renderer = predictor.renderer(info, dataset.path, item.sequence)
    meta = {"index": int(item.index), "sequence": item.sequence, "key": item.key, "split": item.split,
            "timestamp": float(item.timestamp)}
    sample = renderer.render(item.rgb, item.depth, item.scan, index=int(item.index), meta=meta)
    return Sample(sample, renderer.camera, bool(np.any(sample["gt"].numpy() > 0)),
                  f"{dataset.path} frame {frame} ({item.sequence}/{item.key})")


def sample_from_files(predictor: Predictor, image: str | Path, scan: str | Path, rig_path: str | Path,
                      gt: str | Path | None = None) -> Sample:
    """An image, a scan and a rig file (and optionally a 16-bit millimetre ground-truth PNG)."""
    rig: Rig = read_rig(rig_path)
    size = rig.camera.size
    rgb = read_color_image(Path(image), size)
    laser_scan = read_scan_file(Path(scan), rig.laser)
    depth = read_depth_png(Path(gt), size) if gt is not None else np.zeros(size, np.float32)
    renderer = predictor.renderer(rig, rig_path)
    sample = renderer.render(rgb, depth, laser_scan, meta={"index": 0, "image": str(image), "scan": str(scan)})
    return Sample(sample, renderer.camera, gt is not None, f"{image} + {scan}")


# ---- prediction and outputs ----------------------------------------------------------------

def predict_sample(predictor: Predictor, sample: Sample) -> np.ndarray:
    """``(H, W)`` float32 metres: the model on one rendered frame (CPU)."""
    return predict_depth(predictor, sample.sample)


@torch.inference_mode()
def predict_depth(predictor: Predictor, sample: dict[str, Any]) -> np.ndarray:
    """``(H, W)`` float32 metres, clamped: the model on one sample of a view or renderer, on the
    predictor's device."""
    batch = {k: v[None] for k, v in sample.items() if isinstance(v, torch.Tensor)}
    args, kwargs, _ = model_inputs(batch, predictor.input_method, predictor.device,
                                   sparse=accepts_sparse(predictor.model))
    pred = clamp_depth(predictor.model(*args, **kwargs).float(), predictor.depth_range)
    return pred[0, 0].cpu().numpy()


def depth_to_png16(depth: np.ndarray) -> np.ndarray:
    """``(H, W)`` metres -> uint16 millimetres; no value (<= 0, NaN) -> 0; clipped at 65535."""
    d = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float64)
    return np.clip(np.rint(d * 1000.0), 0, 65535).astype(np.uint16)


def preview(sample: Sample, depth: np.ndarray, scale: tuple[float, float] | None = None) -> np.ndarray:
    """RGB | laser scan over the image | prediction | ground truth (if any), one colour range:
    ``scale`` (metres; a stream's, the same for every frame) or the frame's own (that of the
    ground truth if any, else of the prediction)."""
    s = sample.sample
    rgb = np.ascontiguousarray(s["rgb"].numpy().transpose(1, 2, 0))  # (H, W, 3) uint8
    gt = s["gt"][0].numpy() if sample.has_gt else None
    lo, hi = scale or depth_range(gt, depth)
    panels = [rgb, scan_overlay(rgb, s["proj_d"][0].numpy(), lo, hi), colourise_depth(depth, lo, hi)]
    titles = ["RGB", "Laser scan", "Prediction"]
    if gt is not None:
        panels.append(colourise_depth(gt, lo, hi))
        titles.append("Ground truth")
    return side_by_side(panels, titles)


def write_outputs(out: str | Path, predictor: Predictor, sample: Sample, depth: np.ndarray) -> list[Path]:
    """Write :data:`OUTPUTS` into ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / name for name in OUTPUTS]
    if not cv2.imwrite(str(paths[0]), depth_to_png16(depth)):
        raise PredictError(f"{paths[0]}: could not write the PNG")
    np.save(paths[1], depth.astype(np.float32))
    write_rgb_png(paths[2], preview(sample, depth))
    cam = sample.camera
    paths[3].write_text(json.dumps({
        "frame": sample.name, "model": predictor.config.model, "input_method": predictor.input_method,
        "weights": predictor.source, "size": [int(depth.shape[0]), int(depth.shape[1])],
        "camera": {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, "skew": cam.skew,
                   "width": cam.width, "height": cam.height},
        "depth_mm.png": "uint16 millimetres, 0 = no value, clipped at 65535",
        "depth_m.npy": "float32 metres",
    }, indent=2) + "\n")
    return paths


def check_frame_source(image: Path | None, scan: Path | None, rig: Path | None, gt: Path | None,
                       store: str | None, frame: int | None) -> None:
    """Either ``--image``, ``--scan`` and ``--rig`` (and maybe ``--gt``), or ``--store`` and ``--frame``."""
    files = (image, scan, rig)
    if store is not None or frame is not None:
        if store is None or frame is None or any(f is not None for f in (*files, gt)):
            raise PredictError("pass --store with --frame (or with --frames A:B or --split NAME for many "
                               "frames), or --image, --scan and --rig (and --gt)")
    elif any(f is None for f in files):
        raise PredictError("pass --image, --scan and --rig (or --store and --frame; --bag or --store with "
                           "--frames for many frames)")


def native_size(dataset: DatasetHandle | None, frame: int | None, rig: Path | None) -> tuple[int, int]:
    """``(H, W)`` of the frame's own camera: the store sequence's, or the rig file's."""
    if dataset is None:
        cam = read_rig(rig).camera  # type: ignore[arg-type]
        return cam.height, cam.width
    _check_frame(dataset.store, dataset.path, frame)  # type: ignore[arg-type]
    cam = dataset.store[int(frame)].camera  # type: ignore[arg-type]
    return cam.height, cam.width


def _check_frame(store: Any, store_path: str | Path, frame: int) -> None:
    if not 0 <= frame < len(store):
        raise PredictError(f"{store_path}: frame {frame} out of range; the store has {len(store)} "
                           f"frames (0..{len(store) - 1})")


def check_weights_source(checkpoint: Path | None, model: str | None, weights: Path | None,
                         onnx: Path | None = None) -> None:
    """Exactly one of ``--checkpoint``, ``--onnx``, or ``--model`` with ``--weights``."""
    if onnx is not None and (checkpoint is not None or model is not None or weights is not None):
        raise PredictError("pass either --onnx or --checkpoint (or --model with --weights), not both")
    if onnx is not None:
        return
    if checkpoint is not None and (model is not None or weights is not None):
        raise PredictError("pass either --checkpoint or --model with --weights, not both")
    if checkpoint is None and (model is None or weights is None):
        raise PredictError("pass --checkpoint CKPT, --onnx FILE, or --model NAME with --weights PATH")
