"""What a conversion prints at its end: :class:`ConversionSummary`.

It counts the source frames written and found already in the store, in all and per sequence.
Skips are the writer's to count (:class:`~msdpn_data.store.skips.SkipCounts`, which the store
records): the summary reads them from there, so the two never disagree.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from msdpn_data.converters.events import FramePresent, FrameWritten
from msdpn_data.store.info import flagged_text, quality_text
from msdpn_data.store.skips import SkipCounts


@dataclass
class SequenceCounts:
    """One sequence's source frames: written now, found already in the store."""

    written: int = 0
    already_present: int = 0

    def format(self, skipped: Counter[str]) -> str:
        """One line, with the sequence's ``skipped`` frames by reason."""
        parts = [f"{self.written} written"]
        if self.already_present:
            parts.append(f"{self.already_present} already in the store")
        total = sum(skipped.values())
        reasons = ", ".join(f"{reason}: {n}" for reason, n in sorted(skipped.items()))
        parts.append(f"{total} skipped ({reasons})" if total else "0 skipped")
        return ", ".join(parts)


@dataclass
class ConversionSummary:
    """Frames written now, frames found already in the store, and frames skipped by reason
    (``skips``, the writer's count), in all and per sequence; and, once the store is complete,
    its ``store_info`` (scan quality, flagged frames)."""

    written: int = 0
    already_present: int = 0
    skips: SkipCounts = field(default_factory=SkipCounts)
    notes: list[str] = field(default_factory=list)
    sequences: dict[str, SequenceCounts] = field(default_factory=dict)
    store: dict[str, Any] | None = None

    @property
    def skipped(self) -> Counter[str]:
        """Frames skipped, by reason."""
        return self.skips.total

    def count(self, event: FramePresent | FrameWritten) -> None:
        """Count one source frame written now, or found in the store already."""
        seq = self.sequences.setdefault(event.sequence, SequenceCounts())
        for c in (self, seq):
            if isinstance(event, FrameWritten):
                c.written += 1
            else:
                c.already_present += 1

    def format(self) -> str:
        lines = [f"frames written: {self.written}"]
        if self.already_present:
            lines.append(f"frames already in the store (resumed): {self.already_present}")
        lines.append(f"frames skipped: {sum(self.skipped.values())}")
        lines += [f"  {count:>8}  {reason}" for reason, count in sorted(self.skipped.items())]
        for name, counts in self.sequences.items():
            lines.append(f"sequence {name}: {counts.format(self.skips.of(name))}")
            if self.store is not None:
                lines.append(f"  {quality_text(self.store['sequences'][name]['scan_quality'])}")
        if self.store is not None:
            lines.append(f"flagged: {flagged_text(self.store['flagged'], self.store['min_valid_beams'])}")
        lines += self.notes
        return "\n".join(lines)
