"""What the predictor takes and gives: a frame with its rig in, its depth out."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from msdpn_core.calibration import Rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import MsdpnError
from msdpn_core.scan import LaserScan
from msdpn_data.resample import depth_in_camera

#: Where the depth is given (``--output-size``): at the input camera's size, aligned to its
#: colour image (the default), or at the model's input size, as the model made it.
OUTPUT_SIZES = ("camera", "model")


class PredictError(MsdpnError, ValueError):
    """An input (image, scan, ground truth, weights, frame) that cannot be used."""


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
class Sample:
    """One rendered frame and the camera it is rendered in.

    Attributes:
        sample: the renderer's dict of tensors (``rgb`` ``(3, H, W)`` uint8, ``depth``,
            ``proj_d``, ``gt``...).
        camera: the sample's intrinsics (after crop and resize).
        has_gt: whether ``gt`` holds ground truth (store frames, ``--gt``).
        name: what the frame is, for messages and ``prediction.json``.
    """

    sample: dict[str, Any]
    camera: PinholeCamera
    has_gt: bool
    name: str


@dataclass
class DepthFrame:
    """The prediction for one :class:`RigFrame`.

    Attributes:
        frame: the frame it came from.
        depth: ``(h, w)`` float32 metres, clamped to the training depth range, at the model's
            input size (:meth:`at` gives it at the input camera's).
        camera: the camera of ``depth`` (the rig's after crop and resize).
        timings: seconds this frame spent: ``read`` (taking it from the input iterable),
            ``render`` and ``model``.
        rendered: the rendered sample the model saw (for :func:`~msdpn_bench.predict.outputs.preview`).
    """

    frame: RigFrame
    depth: np.ndarray
    camera: PinholeCamera
    timings: dict[str, float]
    rendered: Sample | None = field(default=None, repr=False)

    def at(self, output_size: str = "camera") -> tuple[np.ndarray, PinholeCamera]:
        """The depth and its camera at ``output_size`` (:data:`OUTPUT_SIZES`).

        ``"camera"``: ``(H0, W0)`` float32 metres in the input camera (the rig's), aligned to
        the colour image pixel for pixel as a RealSense's aligned depth is: the crop and
        resize the renderer made are undone exactly (:func:`msdpn_data.resample.depth_in_camera`),
        and a pixel outside the crop gets no value (0). ``"model"``: :attr:`depth` and
        :attr:`camera` as the model made them.
        """
        if output_size == "model":
            return self.depth, self.camera
        if output_size != "camera":
            raise PredictError(f"output size {output_size!r}: expected one of {', '.join(OUTPUT_SIZES)}")
        camera = self.frame.rig.camera
        return depth_in_camera(self.depth, self.camera, camera), camera
