"""Depth for one frame: from an image + scan + rig file, or from a frame of a store.

The frame is rendered exactly as training and evaluation render it: image files are written to
a one-frame temporary store and read back through the same :class:`~msdpn_data.views.DepthView`
(crop, resize, proj-d, ref-d), so a robot's frame meets the model in the geometry it was trained
on. Every beam is kept (no scan dropout). The prediction is at the model's input size, in the
camera of the rendered sample (written to ``prediction.json``). Files written (docs/predict-export.md):

- ``depth_mm.png``: uint16 millimetres, 0 = no value, clipped at 65535 (65.535 m);
- ``depth_m.npy``: ``(H, W)`` float32 metres;
- ``preview.png``: RGB | laser scan | prediction | ground truth (when known), like Fig. 6;
- ``prediction.json``: model, input method, size, the sample camera's intrinsics, units.
"""

from __future__ import annotations

import json
import math
import pickle
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import msdpn_models
import numpy as np
import torch
from msdpn_core.calibration import read_rig
from msdpn_core.calibration.rig import LaserSpec, Rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import MsdpnError
from msdpn_core.scan import LaserScan
from msdpn_data.store import StoreWriter, open_store
from msdpn_data.store.schema import decode_depth
from msdpn_data.views import DepthView, DropoutConfig
from torch import nn

from msdpn_bench import data as bench_data
from msdpn_bench.checkpoint import Checkpoint, load_checkpoint, load_model_state
from msdpn_bench.config import RunConfig, build_config
from msdpn_bench.evaluate import model_from_checkpoint, run_config
from msdpn_bench.models import BenchModelError, accepts_sparse, create, model_inputs
from msdpn_bench.plots import colourise, depth_range, scan_overlay, side_by_side, write_rgb_png
from msdpn_bench.profile import default_input_method

#: The files :func:`write_outputs` writes.
OUTPUTS = ("depth_mm.png", "depth_m.npy", "preview.png", "prediction.json")


class PredictError(MsdpnError, ValueError):
    """An input file (image, scan, ground truth, weights) that cannot be used."""


# ---- input files ---------------------------------------------------------------------------

def read_scan(path: str | Path, laser: LaserSpec) -> LaserScan:
    """A scan file with the rig's laser geometry; formats in docs/predict-export.md.

    - ``.npy``: a 1-D float array of ``laser.beams`` ranges in metres (no pickles).
    - ``.csv`` / ``.txt``: the ranges in metres, beam 0 first, separated by commas, spaces or
      newlines; ``nan``, ``inf`` or an empty field mean no return; lines starting with ``#``
      are comments; a comma at the end of a line is ignored.
    - ``.json``: a list of ranges (``null`` = no return), or an object with ``"ranges"`` and,
      optionally, ``angle_min``, ``angle_increment``, ``range_min``, ``range_max`` (a ROS
      LaserScan message as JSON), which must then agree with the rig's laser.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            ranges = np.load(path, allow_pickle=False)
        elif suffix in (".csv", ".txt"):
            ranges = _text_ranges(path)
        elif suffix == ".json":
            ranges = _json_ranges(path, laser)
        else:
            raise PredictError(f"{path}: unknown scan format {suffix!r}; use .csv, .txt, .npy or .json")
    except (OSError, ValueError) as exc:
        if isinstance(exc, MsdpnError):
            raise
        if isinstance(exc, FileNotFoundError):
            raise PredictError(f"{path}: no such scan file") from None
        raise PredictError(f"{path}: not a readable {suffix[1:]} scan ({str(exc).splitlines()[0]})") from None
    ranges = np.asarray(ranges)
    if ranges.ndim != 1 or not (np.issubdtype(ranges.dtype, np.floating) or np.issubdtype(ranges.dtype, np.integer)):
        raise PredictError(f"{path}: expected a 1-D array of ranges, got {ranges.dtype} {ranges.shape}")
    if ranges.size != laser.beams:
        raise PredictError(f"{path}: {ranges.size} ranges, but the rig's laser has {laser.beams} beams")
    return laser.scan(ranges.astype(np.float32))


def _text_ranges(path: Path) -> np.ndarray:
    values = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if line.lstrip().startswith("#"):
            continue
        # commas separate fields (an empty one is no return); otherwise whitespace does
        line = line.rstrip().removesuffix(",")  # a trailing comma ends a line, it is no field
        items = line.split(",") if "," in line else line.split()
        for item in (i.strip() for i in items):
            try:
                values.append(float(item) if item else math.nan)
            except ValueError:
                raise PredictError(f"{path}: line {n}: {item!r} is not a range in metres") from None
    return np.asarray(values, dtype=np.float64)


def _json_ranges(path: Path, laser: LaserSpec) -> np.ndarray:
    data = json.loads(path.read_text())
    if isinstance(data, dict):
        if "ranges" not in data:
            raise PredictError(f"{path}: a JSON scan object needs a 'ranges' list")
        for key in ("angle_min", "angle_increment", "range_min", "range_max"):
            if key in data and not math.isclose(float(data[key]), getattr(laser, key), rel_tol=1e-6, abs_tol=1e-9):
                raise PredictError(f"{path} [{key}]: {data[key]} disagrees with the rig file's laser "
                                   f"({getattr(laser, key)})")
        data = data["ranges"]
    if not isinstance(data, list):
        raise PredictError(f"{path}: expected a list of ranges or an object with 'ranges'")
    try:
        return np.asarray([math.nan if v is None else float(v) for v in data], dtype=np.float64)
    except (TypeError, ValueError):
        raise PredictError(f"{path}: every range must be a number or null") from None


def read_image(path: str | Path, camera: PinholeCamera) -> np.ndarray:
    """An 8-bit colour (or grey) image of the rig camera's size as ``(H, W, 3)`` uint8 RGB."""
    path = Path(path)
    if not path.is_file():
        raise PredictError(f"{path}: no such image file")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise PredictError(f"{path}: not an image OpenCV can read")
    if img.dtype != np.uint8:
        raise PredictError(f"{path}: expected an 8-bit image, got {img.dtype}")
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    else:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    if img.shape[:2] != (camera.height, camera.width):
        raise PredictError(f"{path}: image is {img.shape[1]}x{img.shape[0]}, but the rig camera is "
                           f"{camera.width}x{camera.height}")
    return img


def read_depth_png(path: str | Path, camera: PinholeCamera) -> np.ndarray:
    """A 16-bit millimetre depth PNG (0 = no value) of the camera's size -> ``(H, W)`` float32 m."""
    path = Path(path)
    if not path.is_file():
        raise PredictError(f"{path}: no such depth file")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint16 or img.ndim != 2:
        raise PredictError(f"{path}: expected a single-channel 16-bit PNG of millimetres")
    if img.shape != (camera.height, camera.width):
        raise PredictError(f"{path}: depth is {img.shape[1]}x{img.shape[0]}, but the rig camera is "
                           f"{camera.width}x{camera.height}")
    return decode_depth(img)


# ---- the model -----------------------------------------------------------------------------

@dataclass
class Predictor:
    """A model in eval mode and the configuration that renders its input.

    Attributes:
        model: the network.
        config: size, crop and seed of the view (the checkpoint's, or built for ``--weights``).
        source: the checkpoint or weights file.
    """

    model: nn.Module
    config: RunConfig
    source: str

    @property
    def input_method(self) -> str:
        """``"rgb"``, ``"proj-d"`` or ``"ref-d"``."""
        return str(self.config["input_method"])


def predictor_from_checkpoint(path: str | Path, size: tuple[int, int] | None = None) -> Predictor:
    """The model of an ``msdpn-bench train`` checkpoint, rendering at its training size (or ``size``)."""
    ckpt = load_checkpoint(path)
    cfg = run_config(ckpt)
    if size is not None:
        cfg.data["data"]["size"] = list(size)
    return Predictor(model_from_checkpoint(ckpt, path).eval(), cfg, str(path))


def predictor_from_weights(name: str, weights: str | Path, input_method: str | None,
                           size: tuple[int, int] | None, model_args: dict[str, Any] | None = None,
                           default_size: tuple[int, int] | None = None) -> Predictor:
    """A registered model filled from a state dict file (``.safetensors``, or a ``.pt``/``.pth``
    read with ``torch.load(weights_only=True)``); renders at ``size`` or ``default_size``.

    ``input_method`` defaults to the model's (proj-d where it takes it).
    """
    from safetensors import SafetensorError, safe_open

    if name not in msdpn_models.list_models():
        raise BenchModelError(f"unknown model {name!r}; registered: {', '.join(msdpn_models.list_models())}")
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
        raise PredictError(f"{weights}: not a state dict file ({str(exc).splitlines()[0]})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise PredictError(f"{weights}: expected a state dict (names -> tensors)")
    model = create(name, input_method, model_args)
    load_model_state(model, Checkpoint({"model": name}, state), weights)
    h, w = size or default_size or (228, 304)
    cfg = build_config("paper", overrides=[f"model={name}", f"input_method={input_method}",
                                           f"data.size=[{h}, {w}]"])
    cfg.data["model_args"][name] = dict(model_args or {})
    return Predictor(model.eval(), cfg, str(weights))


# ---- frames --------------------------------------------------------------------------------

@dataclass
class Sample:
    """One rendered frame and the camera it is rendered in.

    Attributes:
        sample: the view's dict of tensors (``rgb`` ``(3, H, W)``, ``depth``, ``proj_d``, ``gt``...).
        camera: the sample's intrinsics (after crop and resize).
        has_gt: whether ``gt`` holds ground truth (store frames, ``--gt``).
        name: what the frame is, for messages and ``prediction.json``.
    """

    sample: dict[str, Any]
    camera: PinholeCamera
    has_gt: bool
    name: str


def _render(view: DepthView, frame: Any) -> tuple[dict[str, Any], PinholeCamera]:
    sample = view.render(frame)
    return sample, view.sample_geometry(int(frame.index), str(frame.sequence)).camera


def _keep_all(cfg: RunConfig) -> DropoutConfig:
    return DropoutConfig(mode="random", keep_ratio=1.0, seed=int(cfg["seed"]))


def sample_from_store(predictor: Predictor, store_path: str | Path, frame: int) -> Sample:
    """Frame ``frame`` (a store index, as ``msdpn-data info`` counts) of a store."""
    store = open_store(store_path)
    try:
        _check_frame(store, store_path, frame)
        item = store[frame]
        view = bench_data.view(predictor.config, store_path, str(item.split), train=False,
                               dropout=_keep_all(predictor.config))
        sample, camera = _render(view, item)
    finally:
        store.close()
    return Sample(sample, camera, bool(np.any(sample["gt"].numpy() > 0)),
                  f"{store_path} frame {frame} ({item.sequence}/{item.key})")


def sample_from_files(predictor: Predictor, image: str | Path, scan: str | Path, rig_path: str | Path,
                      gt: str | Path | None = None) -> Sample:
    """An image, a scan and a rig file (and optionally a 16-bit millimetre ground-truth PNG)."""
    rig: Rig = read_rig(rig_path)
    rgb = read_image(image, rig.camera)
    laser_scan = read_scan(scan, rig.laser)
    no_gt = np.zeros((rig.camera.height, rig.camera.width), np.float32)
    depth = read_depth_png(gt, rig.camera) if gt is not None else no_gt
    with tempfile.TemporaryDirectory(prefix="msdpn-predict-") as tmp:
        path = Path(tmp) / "frame.h5"
        with StoreWriter.open(path, dataset="predict", depth_units="m", depth_range=(0.0, 65.535),
                              command="msdpn-bench predict", options={}) as writer:
            writer.add_sequence("input", camera=rig.camera, laser_to_camera=rig.laser_to_camera,
                                gravity=tuple(rig.gravity), provenance={"sources": [str(image), str(scan)]})
            writer.add_frame("input", key="0", rgb=rgb, depth=depth, scan=laser_scan, timestamp=0.0,
                             split="test")
        view = bench_data.view(predictor.config, path, "test", train=False, dropout=_keep_all(predictor.config))
        sample = view[0]
        camera = view.sample_geometry(0, "input").camera
    return Sample(sample, camera, gt is not None, f"{image} + {scan}")


# ---- prediction and outputs ----------------------------------------------------------------

@torch.inference_mode()
def predict_sample(predictor: Predictor, sample: Sample) -> np.ndarray:
    """``(H, W)`` float32 metres: the model on one rendered frame (CPU)."""
    batch = {k: v[None] for k, v in sample.sample.items() if isinstance(v, torch.Tensor)}
    args, kwargs, _ = model_inputs(batch, predictor.input_method, torch.device("cpu"),
                                   sparse=accepts_sparse(predictor.model))
    return predictor.model(*args, **kwargs)[0, 0].float().numpy()


def depth_to_png16(depth: np.ndarray) -> np.ndarray:
    """``(H, W)`` metres -> uint16 millimetres; no value (<= 0, NaN) -> 0; clipped at 65535."""
    d = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float64)
    return np.clip(np.rint(d * 1000.0), 0, 65535).astype(np.uint16)


def preview(sample: Sample, depth: np.ndarray) -> np.ndarray:
    """RGB | laser scan over the image | prediction | ground truth (if any), one colour range."""
    s = sample.sample
    rgb = (s["rgb"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8)
    gt = s["gt"][0].numpy() if sample.has_gt else None
    lo, hi = depth_range(gt, depth)
    panels = [rgb, scan_overlay(rgb, s["proj_d"][0].numpy(), lo, hi), colourise(depth, lo, hi)]
    titles = ["RGB", "Laser scan", "Prediction"]
    if gt is not None:
        panels.append(colourise(gt, lo, hi))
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
        "frame": sample.name, "model": predictor.config["model"], "input_method": predictor.input_method,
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
            raise PredictError("pass --store with --frame, or --image, --scan and --rig (and --gt)")
    elif any(f is None for f in files):
        raise PredictError("pass --image, --scan and --rig (or --store and --frame)")


def native_size(store_path: Path | None, frame: int | None, rig: Path | None) -> tuple[int, int]:
    """``(H, W)`` of the frame's own camera: the store sequence's, or the rig file's."""
    if store_path is None:
        cam = read_rig(rig).camera  # type: ignore[arg-type]
        return cam.height, cam.width
    store = open_store(store_path)
    try:
        _check_frame(store, store_path, frame)  # type: ignore[arg-type]
        cam = store[int(frame)].camera  # type: ignore[arg-type]
    finally:
        store.close()
    return cam.height, cam.width


def _check_frame(store: Any, store_path: str | Path, frame: int) -> None:
    if not 0 <= frame < len(store):
        raise PredictError(f"{store_path}: frame {frame} out of range; the store has {len(store)} "
                           f"frames (0..{len(store) - 1})")


def check_weights_source(checkpoint: Path | None, model: str | None, weights: Path | None) -> None:
    """Exactly one of ``--checkpoint`` or ``--model`` with ``--weights``."""
    if checkpoint is not None and (model is not None or weights is not None):
        raise PredictError("pass either --checkpoint or --model with --weights, not both")
    if checkpoint is None and (model is None or weights is None):
        raise PredictError("pass --checkpoint CKPT, or --model NAME with --weights PATH")

