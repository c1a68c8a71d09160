"""The source frames a conversion left out, counted by reason: in all and per sequence.

One count, kept by the writer (:meth:`StoreWriter.skip`), which records it in the store's root
``summary``; a conversion's own summary reads it from there rather than counting again.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any


@dataclass
class SkipCounts:
    """Skipped frames: ``total`` by reason, and ``by_sequence`` (name -> by reason) for the skips
    that named their sequence."""

    total: Counter[str] = field(default_factory=Counter)
    by_sequence: dict[str, Counter[str]] = field(default_factory=dict)

    def add(self, reason: str, sequence: str | None = None) -> None:
        """Count one frame left out for ``reason`` (of ``sequence``, when given)."""
        self.total[reason] += 1
        if sequence is not None:
            self.by_sequence.setdefault(sequence, Counter())[reason] += 1

    def of(self, sequence: str) -> Counter[str]:
        """``sequence``'s skips by reason (empty if it had none)."""
        return self.by_sequence.get(sequence, Counter())

    def summary(self, sequences: Iterable[str]) -> dict[str, Any]:
        """The store summary's part: ``{"skipped": {reason: n}}``, reasons sorted, and
        ``"skipped_by_sequence"`` in the order of ``sequences`` where any skip named one."""
        out: dict[str, Any] = {"skipped": dict(sorted(self.total.items()))}
        if self.by_sequence:
            out["skipped_by_sequence"] = {name: dict(sorted(self.by_sequence[name].items()))
                                          for name in sequences if name in self.by_sequence}
        return out
