"""What a store is written with: :class:`WriterSettings`, checked once when the writer opens.

The settings are recorded twice: in the sidecar's manifest while the conversion runs, and in the
finished store's root attributes. A resumed run must repeat every one of :data:`RESUME_KEYS`,
or it would add frames of another kind to the store.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from msdpn_data.depth_encoding import depth_encoding
from msdpn_data.store import schema
from msdpn_data.store.errors import StoreError

#: Settings a resumed run must repeat exactly. ``command`` is not one: the store keeps the first
#: run's, which resumes it.
RESUME_KEYS = ("format", "schema_version", "backend", "dataset", "depth_units", "depth_range", "options",
               schema.MIN_VALID_BEAMS)


@dataclass(frozen=True)
class WriterSettings:
    """The settings of one store (see :meth:`StoreWriter.open` for each).

    Attributes:
        backend: ``"hdf5"`` or ``"zarr"`` (a name of :data:`~msdpn_data.store.backends.BACKENDS`).
        dataset, depth_units: names.
        depth_range: ``(min, max)`` metres.
        command: the command line that resumes the conversion.
        options: the converter's options, as plain JSON.
        min_valid_beams: the flag threshold, beams.
        batch_frames: frames per committed batch; not recorded, since it changes only how often
            work is committed, not what is written.
    """

    backend: str
    dataset: str
    depth_units: str
    depth_range: tuple[float, float]
    command: str
    options: Any
    min_valid_beams: int
    batch_frames: int

    @classmethod
    def checked(cls, path: Path, *, backend: str, dataset: Any, depth_units: Any, depth_range: Any,
                command: Any, options: Any, min_valid_beams: Any, batch_frames: int) -> WriterSettings:
        """The settings, each checked; a bad one raises StoreError naming ``path``."""
        if not isinstance(dataset, str) or not dataset:
            raise StoreError(f"{path}: dataset must be a non-empty string, got {dataset!r}")
        if depth_units not in ("mm", "m"):
            raise StoreError(f"{path}: depth_units must be 'mm' or 'm', got {depth_units!r}")
        try:
            lo, hi = (float(x) for x in depth_range)
        except (TypeError, ValueError):
            raise StoreError(f"{path}: depth_range must be (min, max) metres, got {depth_range!r}") from None
        if not (0 <= lo < hi < float("inf")):
            raise StoreError(f"{path}: depth_range must satisfy 0 <= min < max < inf, got {depth_range!r}")
        if not isinstance(command, str) or not command:
            raise StoreError(f"{path}: command must be the command line that resumes the conversion")
        options = schema.normalise_json(options, f"{path}: options")
        if batch_frames < 1:
            raise StoreError(f"{path}: batch_frames must be >= 1, got {batch_frames}")
        if isinstance(min_valid_beams, bool) or not isinstance(min_valid_beams, int) or min_valid_beams < 0:
            raise StoreError(f"{path}: min_valid_beams must be an integer >= 0, got {min_valid_beams!r}")
        return cls(backend, dataset, depth_units, (lo, hi), command, options, min_valid_beams, batch_frames)

    @property
    def depth_encoding(self) -> dict[str, Any]:
        """How depth is stored (:func:`msdpn_data.depth_encoding.depth_encoding`)."""
        return depth_encoding(self.depth_range)

    def recorded(self) -> dict[str, Any]:
        """The settings as the manifest records them (JSON); the store's root attributes hold the
        same but ``backend``, which the store's own form says."""
        return {
            "format": schema.FORMAT, "schema_version": schema.SCHEMA_VERSION, "backend": self.backend,
            "dataset": self.dataset, "depth_units": self.depth_units, "depth_range": list(self.depth_range),
            "depth_encoding": self.depth_encoding, "command": self.command, "options": self.options,
            schema.MIN_VALID_BEAMS: self.min_valid_beams,
        }

    def check_resumes(self, path: Path, previous: dict[str, Any], what: str) -> None:
        """Refuse to go on with ``what`` (a manifest or a complete store) if its ``previous``
        settings differ from these in any of :data:`RESUME_KEYS`, naming each."""
        now = self.recorded()
        diff = [k for k in RESUME_KEYS if schema.canonical_json(previous.get(k)) != schema.canonical_json(now[k])]
        if diff:
            detail = "; ".join(f"{k}: {schema.canonical_json(previous.get(k))} there, "
                               f"{schema.canonical_json(now[k])} now" for k in diff)
            raise StoreError(
                f"{path}: cannot resume: {what} was written with other settings ({detail}); "
                f"re-run with the same settings, or delete it to start over"
            )
