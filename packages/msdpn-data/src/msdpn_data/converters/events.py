"""What converting a sequence reports: one event per source frame, per staged batch, and at its end.

:func:`~msdpn_data.converters.sequence.convert_sequence` emits them, in the main process or in a
worker, which sends them on a queue (they pickle); the executor
(:func:`~msdpn_data.converters.executor.run_conversion`) applies them in the main process, which
holds the store: a batch is committed, a sequence done is assembled, a skip is counted by the
writer, and every source frame moves the summary and the progress bar on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from msdpn_data.store.batching import StagedBatch


@dataclass(frozen=True)
class FramePresent:
    """A source frame of ``sequence`` that the store already holds (a resumed conversion)."""

    sequence: str


@dataclass(frozen=True)
class FrameWritten:
    """A source frame of ``sequence``, converted and staged."""

    sequence: str


@dataclass(frozen=True)
class FrameSkipped:
    """A source frame of ``sequence`` left out, for ``reason``."""

    sequence: str
    reason: str


@dataclass(frozen=True)
class BatchStaged:
    """A batch file of ``sequence`` that its stager wrote, to be committed: a sequence's batches
    in the order they were staged."""

    sequence: str
    batch: StagedBatch


@dataclass(frozen=True)
class SequenceDone:
    """``sequence`` is converted: it gets no more frames."""

    sequence: str


#: The events of one source frame each.
FrameEvent = FramePresent | FrameWritten | FrameSkipped
ConversionEvent = FrameEvent | BatchStaged | SequenceDone
