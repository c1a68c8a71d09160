"""What a dataset converter produces: the jobs that convert a dataset, sequence by sequence.

A converter turns a dataset's own layout into :class:`SequenceJob` s: one per sequence, with the
calibration and a list of :class:`FrameJob` s whose ``load`` reads and converts one frame.
:func:`~msdpn_data.converters.executor.run_conversion` then writes them into a store.

Bad input raises a :class:`~msdpn_data.files.SourceFileError` subclass (or core's
``CalibrationError``) whose message names the file and the problem, so the CLI prints it as one
line.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform


class SkipFrame(Exception):
    """Raised by a :class:`FrameJob` loader: the frame is left out, for ``reason``."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class SourceFrame:
    """One converted frame: ``rgb`` ``(H, W, 3)`` uint8, ``depth`` ``(H, W)`` float32 metres
    (0 = none), the 2D ``scan``; in a sequence with a multi-line LiDAR its depth image
    ``lidar_depth`` ``(H, W)`` float32 metres and, where known, its pixels' rings ``lidar_ring``
    ``(H, W)`` uint8."""

    rgb: np.ndarray
    depth: np.ndarray
    scan: LaserScan
    lidar_depth: np.ndarray | None = None
    lidar_ring: np.ndarray | None = None


@dataclass(frozen=True)
class FrameJob:
    """A frame to convert. ``load`` reads it (raising :class:`SkipFrame` to leave it out);
    ``skip_reason`` set means the frame is known unusable without reading it."""

    key: str
    timestamp: float
    load: Callable[[], SourceFrame] | None = None
    skip_reason: str | None = None


@dataclass
class SequenceJob:
    """One sequence: its calibration, split and frames."""

    name: str
    split: str
    camera: PinholeCamera
    laser_to_camera: RigidTransform
    frames: Sequence[FrameJob]
    gravity: tuple[float, float, float] = (0.0, 0.0, -1.0)
    provenance: dict[str, Any] = field(default_factory=dict)
    #: The sequence's multi-line LiDAR, the store's ``lidar`` attribute (docs/store.md), or ``None``.
    lidar: dict[str, Any] | None = None
    #: Builds this job again in a worker process, opening its own sources (``stack`` closes
    #: them): picklable, a ``functools.partial`` of a module-level function. Needed for workers.
    reopen: Callable[[ExitStack], SequenceJob] | None = None
