"""Converting one sequence: its frame jobs read, checked and staged in order, in any process.

:func:`convert_sequence` is the whole conversion of a :class:`~msdpn_data.converters.jobs.
SequenceJob`; the executor runs it in the main process or in worker processes
(:mod:`~msdpn_data.converters.workers`), and what it does is reported as
:mod:`~msdpn_data.converters.events`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import CalibrationError

from msdpn_data.converters.events import (
    BatchStaged,
    ConversionEvent,
    FramePresent,
    FrameSkipped,
    FrameWritten,
)
from msdpn_data.converters.jobs import SequenceJob, SkipFrame, SourceFrame

if TYPE_CHECKING:
    from msdpn_data.store.batching import SequenceStager

#: Why a frame whose 2D scan has no valid beam is skipped (an input a model cannot use).
NO_RETURN = "2D scan has no valid return"


def convert_sequence(job: SequenceJob, stager: SequenceStager, emit: Callable[[ConversionEvent], None]) -> None:
    """Convert ``job``'s frames into ``stager``, in order.

    Each source frame is reported to ``emit`` as :class:`FramePresent` (in the store already),
    :class:`FrameSkipped` or :class:`FrameWritten`, and each batch the stager writes as
    :class:`BatchStaged`, to be committed. On an error the frames converted so far are staged
    and reported first.
    """
    name = job.name

    def stage_rest() -> None:
        staged = stager.flush()
        if staged is not None:
            emit(BatchStaged(name, staged))

    try:
        for item in job.frames:
            if stager.has_frame(item.key):
                emit(FramePresent(name))
                continue
            reason = item.skip_reason
            frame = None
            if reason is None:
                try:
                    frame = item.load()  # type: ignore[misc]
                except SkipFrame as skip:
                    reason = skip.reason
            if frame is not None and not frame.scan.valid.any():
                frame, reason = None, NO_RETURN
            if frame is None:
                emit(FrameSkipped(name, reason))  # type: ignore[arg-type]
                continue
            check_frame_size(frame, job.camera, f"{name}/{item.key}")
            staged = stager.add_frame(key=item.key, rgb=frame.rgb, depth=frame.depth, scan=frame.scan,
                                      timestamp=item.timestamp, split=job.split,
                                      lidar_depth=frame.lidar_depth, lidar_ring=frame.lidar_ring)
            emit(FrameWritten(name))
            if staged is not None:
                emit(BatchStaged(name, staged))
    except (Exception, KeyboardInterrupt):
        stage_rest()
        raise
    stage_rest()


def check_frame_size(frame: SourceFrame, camera: PinholeCamera, where: str) -> None:
    """Refuse a frame whose image size differs from the sequence's camera."""
    if frame.rgb.shape[:2] != camera.size or frame.depth.shape != camera.size:
        raise CalibrationError(
            where,
            f"image is {frame.rgb.shape[1]}x{frame.rgb.shape[0]} but the sequence's camera is "
            f"{camera.width}x{camera.height}",
        )
