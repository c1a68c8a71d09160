"""What every dataset converter shares.

A converter turns a dataset's own layout into :class:`SequenceJob` s: one per sequence, with the
calibration and a list of :class:`FrameJob` s whose ``load`` reads and converts one frame.
:func:`run_conversion` then writes them into a store: it shows a progress bar, skips frames the
store already holds (so an interrupted run continues where it stopped), records the frames it
skips and why, and returns a :class:`ConversionSummary`. With ``workers > 1`` it converts the
sequences in that many processes (:mod:`msdpn_data.converters.workers`); a job's ``reopen``
builds it again there, from the sources.

Bad input raises a :class:`~msdpn_data.files.SourceFileError` subclass (or core's
``CalibrationError``) whose message names the file and the problem, so the CLI prints it as one
line.
"""

from __future__ import annotations

import shlex
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import click
import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import CalibrationError
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform
from tqdm import tqdm

from msdpn_data.files import MissingSourceError, read_color_image

#: Why a frame whose 2D scan has no valid beam is skipped (an input a model cannot use).
NO_RETURN = "2D scan has no valid return"
#: ``--min-valid-beams``' default: frames whose scans have fewer valid beams are kept but
#: flagged, and training views leave them out (docs/store.md says why 100).
MIN_VALID_BEAMS = 100
#: Parameters of the convert commands that change how, not what, they convert: the command the
#: store records leaves them out, so that ``--workers 2`` writes the same store as ``--workers 1``.
NOT_RECORDED = ("help", "workers")


class SkipFrame(Exception):
    """Raised by a :class:`FrameJob` loader: the frame is left out, for ``reason``."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(frozen=True)
class Frame:
    """One converted frame: ``rgb`` ``(H, W, 3)`` uint8, ``depth`` ``(H, W)`` float32 metres
    (0 = none), the 2D ``scan``."""

    rgb: np.ndarray
    depth: np.ndarray
    scan: LaserScan


@dataclass(frozen=True)
class FrameJob:
    """A frame to convert. ``load`` reads it (raising :class:`SkipFrame` to leave it out);
    ``skip_reason`` set means the frame is known unusable without reading it."""

    key: str
    timestamp: float
    load: Callable[[], Frame] | None = None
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
    #: Builds this job again in a worker process, opening its own sources (``stack`` closes
    #: them): picklable, a ``functools.partial`` of a module-level function. Needed for workers.
    reopen: Callable[[ExitStack], SequenceJob] | None = None


@dataclass
class SequenceCounts:
    """One sequence's source frames: written now, found already in the store, skipped by reason."""

    written: int = 0
    already_present: int = 0
    skipped: Counter[str] = field(default_factory=Counter)

    def format(self) -> str:
        parts = [f"{self.written} written"]
        if self.already_present:
            parts.append(f"{self.already_present} already in the store")
        skipped = sum(self.skipped.values())
        reasons = ", ".join(f"{reason}: {n}" for reason, n in sorted(self.skipped.items()))
        parts.append(f"{skipped} skipped ({reasons})" if skipped else "0 skipped")
        return ", ".join(parts)


@dataclass
class ConversionSummary:
    """Frames written now, frames found already in the store, and frames skipped by reason, in
    all and per sequence; and, once the store is complete, its ``store_info`` (scan quality,
    flagged frames)."""

    written: int = 0
    already_present: int = 0
    skipped: Counter[str] = field(default_factory=Counter)
    notes: list[str] = field(default_factory=list)
    sequences: dict[str, SequenceCounts] = field(default_factory=dict)
    store: dict[str, Any] | None = None

    def count(self, sequence: str, outcome: str, reason: str | None = None) -> None:
        """Count one source frame of ``sequence``: ``"written"``, ``"present"`` (in the store
        already) or ``"skipped"`` (for ``reason``)."""
        seq = self.sequences.setdefault(sequence, SequenceCounts())
        for c in (self, seq):
            if outcome == "written":
                c.written += 1
            elif outcome == "present":
                c.already_present += 1
            else:
                c.skipped[reason] += 1  # type: ignore[index]

    def format(self) -> str:
        lines = [f"frames written: {self.written}"]
        if self.already_present:
            lines.append(f"frames already in the store (resumed): {self.already_present}")
        lines.append(f"frames skipped: {sum(self.skipped.values())}")
        lines += [f"  {count:>8}  {reason}" for reason, count in sorted(self.skipped.items())]
        if self.sequences or self.store is not None:
            from msdpn_data.store.info import flagged_text, quality_text

            for name, counts in self.sequences.items():
                lines.append(f"sequence {name}: {counts.format()}")
                if self.store is not None:
                    lines.append(f"  {quality_text(self.store['sequences'][name]['scan_quality'])}")
            if self.store is not None:
                lines.append(f"flagged: {flagged_text(self.store['flagged'], self.store['min_valid_beams'])}")
        lines += self.notes
        return "\n".join(lines)


def run_conversion(writer: Any, jobs: Iterable[SequenceJob], *, progress: bool | None = None,
                   workers: int = 1) -> ConversionSummary:
    """Write every job's frames into an open ``StoreWriter``.

    Args:
        writer: an open ``msdpn_data.store.StoreWriter``.
        jobs: the sequences, in order (the store's order).
        progress: show a tqdm bar; ``None`` shows it only on a terminal.
        workers: convert this many sequences at a time, each in a process of its own; the
            store is the same for any number.
    """
    jobs = list(jobs)
    for job in jobs:  # all first: the store's sequence order, whichever worker ends first
        writer.add_sequence(
            job.name, camera=job.camera, laser_to_camera=job.laser_to_camera,
            gravity=job.gravity, provenance=job.provenance,
        )
    summary = ConversionSummary(sequences={job.name: SequenceCounts() for job in jobs})
    bar = tqdm(total=sum(len(job.frames) for job in jobs), unit="frame", disable=_disable(progress))

    def handle(job: SequenceJob, event: tuple[Any, ...]) -> None:
        if event[0] == "batch":
            writer.commit(event[1])
            return
        if event[0] == "done":  # written into the store now, while the others are converted
            writer.sequence_done(job.name)
            return
        if event[0] == "skipped":
            writer.skip(event[1], job.name)
        summary.count(job.name, *event)
        bar.update(1)

    try:
        if workers > 1 and len(jobs) > 1:
            from msdpn_data.converters.workers import convert_in_workers

            bar.set_description(f"{min(workers, len(jobs))} workers")
            convert_in_workers(jobs, [writer.stager(job.name) for job in jobs], workers, handle)
        else:
            for job in jobs:
                bar.set_description(job.name)
                convert_sequence(job, writer.stager(job.name), lambda event, job=job: handle(job, event))
                handle(job, ("done",))
    finally:
        bar.close()
    return summary


def convert_sequence(job: SequenceJob, stager: Any, emit: Callable[[tuple[Any, ...]], None]) -> None:
    """Convert ``job``'s frames into ``stager`` (a ``SequenceStager``), in order.

    Each source frame is reported to ``emit`` as ``("present",)`` (in the store already),
    ``("skipped", reason)`` or ``("written",)``, and each batch the stager writes as
    ``("batch", staged)``, to be committed. On an error the frames converted so far are staged
    and reported first.
    """
    def stage_rest() -> None:
        staged = stager.flush()
        if staged is not None:
            emit(("batch", staged))

    try:
        for item in job.frames:
            if stager.has_frame(item.key):
                emit(("present",))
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
                emit(("skipped", reason))
                continue
            check_frame_size(frame, job.camera, f"{job.name}/{item.key}")
            staged = stager.add_frame(key=item.key, rgb=frame.rgb, depth=frame.depth, scan=frame.scan,
                                      timestamp=item.timestamp, split=job.split)
            emit(("written",))
            if staged is not None:
                emit(("batch", staged))
    except (Exception, KeyboardInterrupt):
        stage_rest()
        raise
    stage_rest()


def _disable(progress: bool | None) -> bool | None:
    return None if progress is None else not progress


def check_frame_size(frame: Frame, camera: PinholeCamera, where: str) -> None:
    """Refuse a frame whose image size differs from the sequence's camera."""
    if frame.rgb.shape[:2] != camera.size or frame.depth.shape != camera.size:
        raise CalibrationError(
            where,
            f"image is {frame.rgb.shape[1]}x{frame.rgb.shape[0]} but the sequence's camera is "
            f"{camera.width}x{camera.height}",
        )


def match_nearest(query: np.ndarray, reference: np.ndarray, tolerance: float) -> np.ndarray:
    """For each query time, the index of the nearest reference time within ``tolerance``.

    Args:
        query: ``(N,)`` times, seconds.
        reference: ``(M,)`` times, seconds, any order.
        tolerance: largest accepted ``|query - reference|``, seconds (inclusive).

    Returns:
        ``(N,)`` int64 indices into ``reference``; ``-1`` where nothing is within tolerance.
    """
    q = np.asarray(query, dtype=np.float64).reshape(-1)
    r = np.asarray(reference, dtype=np.float64).reshape(-1)
    out = np.full(q.size, -1, dtype=np.int64)
    if r.size == 0 or q.size == 0:
        return out
    order = np.argsort(r, kind="stable")
    rs = r[order]
    right = np.clip(np.searchsorted(rs, q), 0, rs.size - 1)
    left = np.clip(right - 1, 0, rs.size - 1)
    pick = np.where(np.abs(rs[left] - q) <= np.abs(rs[right] - q), left, right)
    ok = np.abs(rs[pick] - q) <= tolerance + 1e-12
    out[ok] = order[pick[ok]]
    return out


def require_dir(path: Path, what: str) -> Path:
    """``path`` if it is a folder, else :class:`MissingSourceError` naming ``what``."""
    if not Path(path).is_dir():
        raise MissingSourceError(path, f"{what} folder not found")
    return Path(path)


def image_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` of an image file, read from the image itself."""
    h, w = read_color_image(path).shape[:2]
    return w, h


def resume_command(ctx: click.Context) -> str:
    """The shell command that re-runs this click invocation (shown to resume a store).

    The program is always spelled ``msdpn-data``, however it was started (``python -m ...``).
    """
    names, c = [], ctx
    while c.parent is not None:
        names.append(c.info_name or "")
        c = c.parent
    parts = ["msdpn-data", *reversed(names)]
    for param in ctx.command.params:
        value = ctx.params.get(param.name)
        if isinstance(param, click.Argument):
            parts += [str(v) for v in (value if param.nargs != 1 else [value])]
            continue
        if value is None or value == () or param.name in NOT_RECORDED:
            continue
        flag = max(param.opts, key=len)
        if getattr(param, "is_flag", False):
            if value:
                parts.append(param.opts[0])
            elif param.secondary_opts:
                parts.append(param.secondary_opts[0])
            continue
        for v in value if getattr(param, "multiple", False) else [value]:
            parts += [flag, str(v)]
    return shlex.join(parts)


def parse_groups(spec: Sequence[str], option: str) -> dict[str, str]:
    """Parse ``NAME=ITEM,ITEM-ITEM`` specs into ``{item: NAME}``; ranges of digits expand.

    ``("train=00-02,05", "test=03")`` gives ``{"00": "train", "01": "train", ..., "03": "test"}``.
    Items keep the zero padding of the range's first bound. A pattern item (with ``*``) is kept
    as is, to be matched with :func:`fnmatch.fnmatch`.
    """
    out: dict[str, str] = {}
    for entry in spec:
        name, sep, items = entry.partition("=")
        if not sep or not name or not items:
            raise click.BadParameter(f"expected NAME=ITEMS, got {entry!r}", param_hint=option)
        for item in expand_items(items, option):
            out[item] = name
    return out


def expand_items(items: str, option: str) -> list[str]:
    """``"00-02,05"`` -> ``["00", "01", "02", "05"]``; non-numeric items are kept verbatim."""
    out: list[str] = []
    for part in filter(None, (p.strip() for p in items.split(","))):
        lo, dash, hi = part.partition("-")
        if dash and lo.isdigit() and hi.isdigit():
            if int(hi) < int(lo):
                raise click.BadParameter(f"empty range {part!r}", param_hint=option)
            out += [f"{i:0{len(lo)}d}" for i in range(int(lo), int(hi) + 1)]
        else:
            out.append(part)
    return out
