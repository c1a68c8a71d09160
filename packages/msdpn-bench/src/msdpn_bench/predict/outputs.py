"""What single-frame ``msdpn-bench predict`` writes, and the pictures every output shares.

- ``depth_mm.png``: uint16 millimetres, 0 = no value, clipped at 65535 (65.535 m);
- ``depth_m.npy``: ``(H, W)`` float32 metres;
- ``preview.png``: RGB | laser scan | prediction | ground truth (when known), like the paper's
  Figs. 8 and 9, at the model's input size (what the model saw), with a colour bar of the depth
  (and, with ground truth, the error and its bar);
- ``prediction.json``: model, input method, size, the depth's camera intrinsics, units.

The depth files are at the input camera's size by default, aligned to its image
(:meth:`~msdpn_bench.predict.frames.DepthFrame.at`); ``output_size="model"`` keeps the model's.
Each replaces what ``out`` held whole or not at all (:func:`msdpn_core.atomic.atomic_write`):
a run that fails or is killed leaves the previous file.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import cv2
import numpy as np
from msdpn_core.atomic import atomic_write
from msdpn_data.colour import DEPTH_MAP, depth_range

from msdpn_bench.pictures import draw_row, preview_row
from msdpn_bench.predict.frames import DepthFrame, PredictError, Sample
from msdpn_bench.predict.predictor import Predictor

#: The files :func:`write_outputs` writes.
OUTPUTS = ("depth_mm.png", "depth_m.npy", "preview.png", "prediction.json")


def depth_to_png16(depth: np.ndarray) -> np.ndarray:
    """``(H, W)`` metres -> uint16 millimetres; no value (<= 0, NaN) -> 0; clipped at 65535."""
    d = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float64)
    return np.clip(np.rint(d * 1000.0), 0, 65535).astype(np.uint16)


def png_bytes(image: np.ndarray) -> bytes:
    """``image`` (OpenCV's channel order: BGR, or one channel of uint8 or uint16) as PNG bytes."""
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise PredictError("could not encode a PNG")
    return buf.tobytes()


def preview(sample: Sample, depth: np.ndarray, scale: tuple[float, float] | None = None,
            colour_map: str = DEPTH_MAP) -> np.ndarray:
    """RGB | laser scan over the image | prediction | ground truth (if any), one colour range,
    then its colour bar (:func:`msdpn_bench.pictures.preview_row`): ``scale`` (metres; a
    stream's, the same for every frame) or the frame's own (that of the ground truth if any,
    else of the prediction); with ground truth, the error and its bar after."""
    s = sample.sample
    rgb = np.ascontiguousarray(s["rgb"].numpy().transpose(1, 2, 0))  # (H, W, 3) uint8
    gt = s["gt"][0].numpy() if sample.has_gt else None
    return draw_row(preview_row(rgb, s["proj_d"][0].numpy(), depth, gt, scale or depth_range(gt, depth), colour_map))


def write_outputs(out: str | Path, predictor: Predictor, result: DepthFrame, output_size: str = "camera") -> list[Path]:
    """Write :data:`OUTPUTS` of ``result`` (:meth:`Predictor.predict_frame`'s) into ``out``, the
    depth at ``output_size`` (``"camera"`` or ``"model"``), each in one step, all four made before
    the first replaces its previous file; returns their paths."""
    out = Path(out)
    depth, cam = result.at(output_size)
    npy = io.BytesIO()
    np.save(npy, depth.astype(np.float32))
    meta = json.dumps({
        "frame": result.frame.name, "model": predictor.config.model, "input_method": predictor.input_method,
        "weights": predictor.source, "size": [int(depth.shape[0]), int(depth.shape[1])],
        "output_size": output_size, "input_size": list(predictor.config.size),
        "camera": {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, "skew": cam.skew,
                   "width": cam.width, "height": cam.height},
        "depth_mm.png": "uint16 millimetres, 0 = no value, clipped at 65535",
        "depth_m.npy": "float32 metres",
    }, indent=2) + "\n"
    contents = [png_bytes(depth_to_png16(depth)), npy.getvalue(),
                png_bytes(preview(result.rendered, result.depth)[:, :, ::-1]), meta.encode()]  # type: ignore[arg-type]
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / name for name in OUTPUTS]
    for path, data in zip(paths, contents, strict=True):
        with atomic_write(path) as tmp:
            tmp.write_bytes(data)
    return paths
