"""Writing a converter's jobs into a store: :func:`run_conversion`.

It declares every sequence, converts them (:func:`~msdpn_data.converters.sequence.
convert_sequence`) one after the other here, or with ``workers > 1`` that many at a time in
processes of their own (:mod:`~msdpn_data.converters.workers`; a job's ``reopen`` builds it
again there, from the sources), and applies what they report
(:mod:`~msdpn_data.converters.events`) to the store: it shows a progress bar, skips frames the
store already holds (so an interrupted run continues where it stopped), records the frames it
skips and why, and returns a :class:`~msdpn_data.converters.summary.ConversionSummary`.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

from tqdm import tqdm

from msdpn_data.converters.events import BatchStaged, ConversionEvent, FrameSkipped, SequenceDone
from msdpn_data.converters.jobs import SequenceJob
from msdpn_data.converters.sequence import convert_sequence
from msdpn_data.converters.summary import ConversionSummary, SequenceCounts
from msdpn_data.converters.workers import convert_in_workers

if TYPE_CHECKING:
    from msdpn_data.store.writer import StoreWriter


def run_conversion(writer: StoreWriter, jobs: Iterable[SequenceJob], *, progress: bool | None = None,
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
            gravity=job.gravity, provenance=job.provenance, lidar=job.lidar,
        )
    summary = ConversionSummary(skips=writer.skips, sequences={job.name: SequenceCounts() for job in jobs})
    bar = tqdm(total=sum(len(job.frames) for job in jobs), unit="frame",
               disable=None if progress is None else not progress)

    def handle(event: ConversionEvent) -> None:
        if isinstance(event, BatchStaged):
            writer.commit(event.batch)
        elif isinstance(event, SequenceDone):  # written into the store now, while the others are converted
            writer.sequence_done(event.sequence)
        else:
            if isinstance(event, FrameSkipped):
                writer.skip(event.reason, event.sequence)
            else:
                summary.count(event)
            bar.update(1)

    try:
        if workers > 1 and len(jobs) > 1:
            bar.set_description(f"{min(workers, len(jobs))} workers")
            convert_in_workers(jobs, [writer.stager(job.name) for job in jobs], workers, handle)
        else:
            for job in jobs:
                bar.set_description(job.name)
                convert_sequence(job, writer.stager(job.name), handle)
                handle(SequenceDone(job.name))
    finally:
        bar.close()
    return summary
