"""The one place msdpn-ros calls msdpn-bench's prediction API: load the weights, predict a frame.

A frame is rendered by the same :class:`~msdpn_data.render.FrameRenderer` that single-frame
``msdpn-bench predict`` uses (its size, crop and input method, every beam kept), so the node's
depth is the depth ``predict`` writes for the same image, scan and rig.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from msdpn_bench import predict as bench_predict
from msdpn_core.calibration import Rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan

from msdpn_ros.settings import NodeError


@dataclass(frozen=True)
class Prediction:
    """The depth of one frame.

    Attributes:
        depth: ``(h, w)`` float32 metres, clamped to the training depth range.
        camera: the intrinsics of ``depth`` (the rig's camera after crop and resize).
    """

    depth: np.ndarray
    camera: PinholeCamera


class FramePredictor:
    """A model loaded once, predicting one frame at a time.

    Args:
        checkpoint: an ``msdpn-bench train`` checkpoint, or ``None``.
        onnx: an ``msdpn-bench export --format onnx`` file, or ``None``.
        device: ``"auto"``, ``"cpu"`` or ``"cuda"``.
    """

    def __init__(self, checkpoint: Path | None, onnx: Path | None, device: str) -> None:
        if onnx is not None:
            raise NodeError(f"{onnx}: --onnx needs msdpn-bench's ONNX prediction backend "
                            "(msdpn_bench.predict.load_predictor), which this msdpn-bench lacks; "
                            "use --checkpoint")
        if device == "cuda" or (device == "auto" and torch.cuda.is_available()):
            raise NodeError("this msdpn-bench predicts on the CPU only; pass --device cpu")
        self.predictor = bench_predict.predictor_from_checkpoint(checkpoint)
        self.source = str(checkpoint)
        self._renderer: tuple[Rig, Any] | None = None

    @property
    def size(self) -> tuple[int, int]:
        """``(h, w)``: the size depth is predicted at."""
        return tuple(self.predictor.config.size)  # type: ignore[return-value]

    def predict(self, rgb: np.ndarray, scan: LaserScan, rig: Rig, *, stamp: float, frame_id: str,
                index: int, name: str) -> Prediction:
        """The depth of one frame.

        Args:
            rgb: ``(H, W, 3)`` uint8, of the rig camera's size.
            scan: the paired scan.
            rig: the camera, the laser-to-camera transform and gravity.
            stamp: seconds, the image's stamp.
            frame_id: the image's frame.
            index: the frame's number since the node started.
            name: where the rig comes from (the rig file, or the topics), for messages.
        """
        if self._renderer is None or self._renderer[0] is not rig:
            self._renderer = (rig, self.predictor.renderer(rig, name))
        renderer = self._renderer[1]
        sample = renderer.render(rgb, np.zeros(rgb.shape[:2], np.float32), scan, index=index)
        return Prediction(bench_predict.predict_depth(self.predictor, sample), renderer.camera)
