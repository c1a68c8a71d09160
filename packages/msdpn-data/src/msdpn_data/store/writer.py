"""The one writer every converter uses: append-only, resumable, safe against ``kill -9``.

Frames are buffered and committed in batches to the sidecar ``PATH.partial/`` (see
:mod:`msdpn_data.store.sidecar`); nothing is written at ``PATH`` until the ``with`` block ends
without an exception. Then the store is assembled under a temporary name inside the sidecar and
renamed to ``PATH`` in one step, so ``PATH`` is either absent or a complete store. A re-run of the
same command finds the committed batches, answers ``has_frame`` from them and carries on.

Frames are checked, encoded and written into batch files by :class:`~msdpn_data.store.batching.
SequenceStager` s: the writer's own, one per sequence, or those it hands to worker processes
(:meth:`StoreWriter.stager`), whose batches it commits (:meth:`StoreWriter.commit`).
"""

from __future__ import annotations

import os
import shutil
from collections import Counter
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

from msdpn_data.depth_encoding import depth_encoding
from msdpn_data.store import schema, sidecar
from msdpn_data.store.assemble import SequencePlan, StoreAssembler
from msdpn_data.store.backends import BACKENDS, backend_for
from msdpn_data.store.batching import SequenceStager, StagedBatch
from msdpn_data.store.errors import StoreError, StoreIncompleteError

#: Settings a resumed run must repeat exactly.
_RESUME_KEYS = ("format", "schema_version", "backend", "dataset", "depth_units", "depth_range", "options",
                schema.MIN_VALID_BEAMS)
#: The ``writer`` root attribute of the stores this version writes.
WRITER = "msdpn-data 0.1.0"


class StoreWriter:
    """Writes one store. Create it with :meth:`StoreWriter.open` and use it as a context manager."""

    def __init__(self, path: Path, settings: dict[str, Any], *, batch_frames: int,
                 complete: Any = None) -> None:
        self.path = path
        self.partial = sidecar.partial_dir(path)
        self._settings = settings
        self._batch_frames = batch_frames
        self._complete = complete  # the finished Store when PATH was already complete
        self._sequences: dict[str, dict[str, Any]] = {s["name"]: s for s in settings["sequences"]}
        self._keys: dict[str, set[str]] = {name: set() for name in self._sequences}
        self._batches: list[sidecar.BatchIndex] = []
        self._stagers: dict[str, SequenceStager] = {}  # add_frame's own, one per sequence
        self._buffer_sequence: str | None = None  # the sequence add_frame last buffered
        self._written = 0
        self._skipped: Counter[str] = Counter()
        self._skipped_by_sequence: dict[str, Counter[str]] = {}
        self._done: set[str] = set()  # sequences that get no more frames (sequence_done)
        self._assembler: StoreAssembler | None = None  # PATH.partial/assembling.*: written so far
        self._assembled = 0  # how many sequences, in order, it holds
        self._closed = False
        self._lock: int | None = None  # the flock'd file descriptor of PATH.partial/lock
        if complete is not None:
            for name in complete.sequences:
                self._keys[name] = set(complete.keys_of(name))
        else:
            self._batches = sidecar.list_batches(self.partial)
            for b in self._batches:
                if b.sequence not in self._keys:
                    raise StoreError(f"{b.path}: batch of sequence {b.sequence!r}, which the manifest "
                                     f"does not list; delete {self.partial} to start over")
                self._keys[b.sequence].update(b.key)

    # ------------------------------------------------------------ opening

    @classmethod
    def open(
        cls,
        path: str | Path,
        *,
        dataset: str,
        depth_units: str,
        depth_range: tuple[float, float],
        command: str,
        options: dict[str, Any],
        backend: str | None = None,
        batch_frames: int = 64,
        min_valid_beams: int = 0,
    ) -> StoreWriter:
        """Start, or resume, writing the store at ``path``.

        Args:
            path: ``*.h5`` / ``*.hdf5`` for HDF5, ``*.zarr`` for zarr (or pass ``backend``).
            dataset: the dataset name.
            depth_units: ``"mm"`` or ``"m"``, the unit metrics are reported in.
            depth_range: ``(min, max)`` metres, the valid ground-truth range; ``max`` above
                65.535 m selects uint32 millimetre depth.
            command: the command line that resumes this conversion (shown when incomplete).
            options: the converter's options (JSON); resuming with other options is refused.
            backend: ``"hdf5"`` or ``"zarr"``, overriding the suffix.
            batch_frames: frames per committed batch (work lost to a kill is at most this).
            min_valid_beams: flag the frames whose scans have fewer valid beams (the store's
                ``flags``; views leave flagged frames out); 0 flags none.

        If ``path`` already holds a complete store written with the same settings, the writer
        only answers ``has_frame`` (every frame is there) and adding frames is refused.
        """
        path = Path(path)
        backend = backend_for(path, backend)
        settings = _settings(path, backend, dataset, depth_units, depth_range, command, options)
        if batch_frames < 1:
            raise StoreError(f"{path}: batch_frames must be >= 1, got {batch_frames}")
        if isinstance(min_valid_beams, bool) or not isinstance(min_valid_beams, int) or min_valid_beams < 0:
            raise StoreError(f"{path}: min_valid_beams must be an integer >= 0, got {min_valid_beams!r}")
        settings[schema.MIN_VALID_BEAMS] = min_valid_beams
        partial = sidecar.partial_dir(path)
        if path.exists():
            return cls._open_complete(path, settings, batch_frames)
        partial.mkdir(parents=True, exist_ok=True)
        lock = sidecar.lock(path)
        try:
            if (partial / sidecar.MANIFEST).exists():
                previous = sidecar.read_manifest(partial)
                _check_same(path, previous, settings, "the unfinished conversion in " + str(partial))
                settings = settings | previous  # keep its sequences and the command that started it
            sidecar.remove_stray_tmp(partial)
            sidecar.write_manifest(partial, settings)
            writer = cls(path, settings, batch_frames=batch_frames)
        except BaseException:
            os.close(lock)
            raise
        writer._lock = lock
        return writer

    @classmethod
    def _open_complete(cls, path: Path, settings: dict[str, Any], batch_frames: int) -> StoreWriter:
        from msdpn_data.store.reader import open_store

        try:
            store = open_store(path)
        except StoreIncompleteError:
            raise
        except StoreError as exc:
            raise StoreError(f"{path} exists and is not a complete msdpn store ({exc}); "
                             f"move or delete it") from None
        previous = {k: store.attrs_all[k] for k in _RESUME_KEYS if k != "backend"} | {"backend": store.backend}
        _check_same(path, previous, settings, "the complete store")
        partial = sidecar.partial_dir(path)
        if partial.exists():  # killed after the final rename, before the clean-up
            shutil.rmtree(partial)
        done = settings | {"sequences": [
            {"name": name, **_sequence_json(info.camera, info.laser_to_camera, info.gravity, info.provenance)}
            for name, info in store.sequences.items()
        ]}
        return cls(path, done, batch_frames=batch_frames, complete=store)

    # ------------------------------------------------------------ context manager

    def __enter__(self) -> StoreWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.close(complete=False)

    # ------------------------------------------------------------ writing

    def add_sequence(
        self,
        name: str,
        *,
        camera: PinholeCamera,
        laser_to_camera: RigidTransform,
        gravity: tuple[float, float, float] = (0.0, 0.0, -1.0),
        provenance: dict[str, Any],
    ) -> None:
        """Declare a sequence (idempotent for the same values; a resumed run repeats it).

        Args:
            name: the sequence (scene, drive) id; no ``/``.
            camera: intrinsics and the image size every frame of the sequence has.
            laser_to_camera: maps laser-frame points into the camera frame, metres.
            gravity: unit vector in the laser frame pointing down.
            provenance: JSON: source paths, tool version, options.
        """
        self._check_open()
        schema.check_name(name, f"{self.path}: sequence name")
        if not isinstance(camera, PinholeCamera):
            raise StoreError(f"{self.path}: sequence {name}: camera must be a PinholeCamera")
        if not isinstance(laser_to_camera, RigidTransform):
            raise StoreError(f"{self.path}: sequence {name}: laser_to_camera must be a RigidTransform")
        entry = {"name": name, **_sequence_json(
            camera, laser_to_camera, schema.check_gravity(gravity, f"{self.path}: sequence {name}"),
            schema.normalise_json(provenance, f"{self.path}: sequence {name}: provenance"),
        )}
        known = self._sequences.get(name)
        if known is not None:
            if schema.canonical_json(known) != schema.canonical_json(entry):
                changed = [k for k in entry if schema.canonical_json(entry[k]) != schema.canonical_json(known.get(k))]
                raise StoreError(
                    f"{self.path}: sequence {name} was added before with another "
                    f"{', '.join(changed)}; a resumed conversion must repeat the same values"
                )
            return
        if self._complete is not None:
            raise StoreError(f"{self.path} is already complete without sequence {name}; "
                             f"delete it to convert again")
        self._sequences[name] = entry
        self._keys.setdefault(name, set())
        self._settings = self._settings | {"sequences": [*self._settings["sequences"], entry]}
        sidecar.write_manifest(self.partial, self._settings)

    def has_frame(self, sequence: str, key: str) -> bool:
        """Whether the frame ``key`` of ``sequence`` is already written (committed or buffered)."""
        return key in self._keys.get(sequence, ())

    def add_frame(
        self,
        sequence: str,
        *,
        key: str,
        rgb: np.ndarray,
        depth: np.ndarray,
        scan: LaserScan,
        timestamp: float,
        split: str,
    ) -> None:
        """Append one frame.

        Args:
            sequence: a name given to :meth:`add_sequence`.
            key: the frame's unique key within the sequence (what ``has_frame`` checks).
            rgb: ``(H, W, 3)`` uint8, the sequence camera's size.
            depth: ``(H, W)`` metres, 0 (or NaN) = no ground truth; stored to the millimetre.
            scan: the raw 2D scan.
            timestamp: seconds.
            split: e.g. ``"train"``, ``"val"``, ``"test"``.
        """
        self._check_open()
        if sequence not in self._sequences:
            raise StoreError(f"{self.path}: frame {sequence}/{key}: unknown sequence {sequence!r}; "
                             f"call add_sequence first")
        self._check_not_done(sequence)
        if self._buffer_sequence not in (None, sequence):  # a batch holds one sequence's run of frames
            self.flush()
        stager = self._stagers.get(sequence)
        if stager is None:
            stager = self._stagers[sequence] = self.stager(sequence)
        staged = stager.add_frame(key=key, rgb=rgb, depth=depth, scan=scan, timestamp=timestamp, split=split)
        self._buffer_sequence = sequence
        self._keys[sequence].add(key)
        self._written += 1
        if staged is not None:
            self._commit(staged)

    def stager(self, sequence: str) -> SequenceStager:
        """A new stager of ``sequence``'s frames, which another process may fill: it knows the
        frames already written, and its batches are committed with :meth:`commit`."""
        self._check_open()
        if sequence not in self._sequences:
            raise StoreError(f"{self.path}: unknown sequence {sequence!r}; call add_sequence first")
        cam = self._sequences[sequence]["camera"]
        return SequenceStager(self.path, sequence, size=(cam["height"], cam["width"]),
                              depth_encoding=self._settings["depth_encoding"],
                              batch_frames=self._batch_frames, known=self._keys[sequence],
                              complete=self._complete is not None)

    def commit(self, staged: StagedBatch) -> None:
        """Commit a batch that a :meth:`stager`'s stager wrote. The batches of a sequence must be
        committed in the order they were staged (that is the frames' order in the store)."""
        self._check_open()
        known = self._keys.get(staged.sequence)
        if known is None:
            raise StoreError(f"{self.path}: batch of unknown sequence {staged.sequence!r}")
        self._check_not_done(staged.sequence)
        again = next((k for k in staged.key if k in known), None)
        if again is not None:
            raise StoreError(f"{self.path}: frame {staged.sequence}/{again}: already in the store")
        known.update(staged.key)
        self._written += len(staged.key)
        self._commit(staged)

    def _commit(self, staged: StagedBatch) -> None:
        number = self._batches[-1].number + 1 if self._batches else 0
        path = sidecar.commit_batch(staged.path, self.partial, number)
        self._batches.append(sidecar.BatchIndex(path, number, staged.sequence, staged.key,
                                                staged.split, staged.beams_max))

    def sequence_done(self, sequence: str) -> None:
        """``sequence`` gets no more frames: write it into the store being assembled, as soon as
        the sequences before it are done too. A conversion calls this as each sequence ends, so
        that assembling overlaps converting the rest; ``close`` does it for every sequence."""
        self._check_open()
        if sequence not in self._sequences:
            raise StoreError(f"{self.path}: unknown sequence {sequence!r}")
        if self._complete is None:
            self._done.add(sequence)
            self._assemble_ready()

    def _check_not_done(self, sequence: str) -> None:
        if sequence in self._done:
            raise StoreError(f"{self.path}: sequence {sequence} is done (sequence_done); "
                             f"it takes no more frames")

    def skip(self, reason: str, sequence: str | None = None) -> None:
        """Count one source frame that was not written, under ``reason`` (and ``sequence``'s)."""
        self._skipped[str(reason)] += 1
        if sequence is not None:
            self._skipped_by_sequence.setdefault(sequence, Counter())[str(reason)] += 1

    def summary(self) -> dict[str, Any]:
        """``{"written": frames added by this run, "frames": frames in the store,
        "skipped": {reason: count}}``."""
        total = sum(len(k) for k in self._keys.values())
        return {"written": self._written, "frames": total, "skipped": dict(sorted(self._skipped.items()))}

    def flush(self) -> None:
        """Commit the frames :meth:`add_frame` buffered, one batch per sequence (atomic)."""
        for stager in self._stagers.values():
            staged = stager.flush()
            if staged is not None:
                self._commit(staged)
        self._buffer_sequence = None

    def close(self, *, complete: bool = True) -> None:
        """Commit what is buffered; with ``complete``, assemble the store at ``PATH``."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._complete is None:
                self.flush()
                if complete:
                    self._assemble()
            else:
                self._complete.close()
        finally:
            if self._assembler is not None:  # unfinished: the next run deletes it
                self._assembler.close()
            if self._lock is not None:
                os.close(self._lock)
                self._lock = None

    # ------------------------------------------------------------ assembling

    def _assemble_ready(self) -> None:
        """Write the done sequences that follow the ones written, in the store's order."""
        names = [q["name"] for q in self._settings["sequences"]]
        while self._assembled < len(names) and names[self._assembled] in self._done:
            self.flush()  # add_frame's buffer may hold its last frames
            self._assembler_now().add(self._plan(self._sequences[names[self._assembled]]))
            self._assembled += 1

    def _assembler_now(self) -> StoreAssembler:
        if self._assembler is None:
            s = self._settings
            tmp = self._assembling_path()
            _remove(tmp)  # left by a killed run
            self._assembler = StoreAssembler(tmp, s["backend"], depth_dtype=s["depth_encoding"]["dtype"],
                                             min_valid_beams=s[schema.MIN_VALID_BEAMS])
        return self._assembler

    def _assembling_path(self) -> Path:
        return self.partial / ("assembling" + BACKENDS[self._settings["backend"]].suffix)

    def _assemble(self) -> None:
        s = self._settings
        splits = sorted({x for b in self._batches for x in b.split})
        if len(splits) > 255:
            raise StoreError(f"{self.path}: {len(splits)} distinct splits; at most 255 are supported")
        self._done.update(q["name"] for q in s["sequences"])
        self._assemble_ready()
        root = {k: s[k] for k in ("format", "schema_version", "dataset", "depth_units", "depth_range",
                                  "depth_encoding", "command", "options", schema.MIN_VALID_BEAMS)}
        summary: dict[str, Any] = {"frames": sum(len(b.key) for b in self._batches),
                                   "skipped": dict(sorted(self._skipped.items()))}
        if self._skipped_by_sequence:
            summary["skipped_by_sequence"] = {
                q["name"]: dict(sorted(self._skipped_by_sequence[q["name"]].items()))
                for q in s["sequences"] if q["name"] in self._skipped_by_sequence
            }
        root |= {"sequences": [q["name"] for q in s["sequences"]], "splits": splits,
                 "summary": summary, "writer": WRITER}
        self._assembler_now().finish(root)
        self._assembler = None
        tmp = self._assembling_path()
        tmp.replace(self.path)
        sidecar.fsync_dir(self.path.parent)
        shutil.rmtree(self.partial)

    def _plan(self, seq: dict[str, Any]) -> SequencePlan:
        batches = [b for b in self._batches if b.sequence == seq["name"]]
        cam = seq["camera"]

        def blocks():  # noqa: ANN202 - a generator of FrameBlock
            for b in batches:
                yield sidecar.read_batch(b)

        return SequencePlan(
            name=seq["name"], attrs={k: v for k, v in seq.items() if k != "name"},
            num_frames=sum(len(b.key) for b in batches), height=cam["height"], width=cam["width"],
            beams_max=max((b.beams_max for b in batches), default=0), blocks=blocks,
        )

    def _check_open(self) -> None:
        if self._closed:
            raise StoreError(f"{self.path}: the writer is closed")


def _settings(path: Path, backend: str, dataset: Any, depth_units: Any, depth_range: Any,
              command: Any, options: Any) -> dict[str, Any]:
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
    return {
        "format": schema.FORMAT, "schema_version": schema.SCHEMA_VERSION, "backend": backend,
        "dataset": dataset, "depth_units": depth_units, "depth_range": [lo, hi],
        "depth_encoding": depth_encoding((lo, hi)), "command": command,
        "options": schema.normalise_json(options, f"{path}: options"), "sequences": [],
    }


def _check_same(path: Path, previous: dict[str, Any], settings: dict[str, Any], what: str) -> None:
    diff = [k for k in _RESUME_KEYS if schema.canonical_json(previous.get(k)) != schema.canonical_json(settings[k])]
    if diff:
        detail = "; ".join(f"{k}: {schema.canonical_json(previous.get(k))} there, "
                           f"{schema.canonical_json(settings[k])} now" for k in diff)
        raise StoreError(
            f"{path}: cannot resume: {what} was written with other settings ({detail}); "
            f"re-run with the same settings, or delete it to start over"
        )


def _sequence_json(camera: PinholeCamera, laser_to_camera: RigidTransform, gravity: Any,
                   provenance: Any) -> dict[str, Any]:
    return {
        "camera": schema.camera_to_json(camera),
        "laser_to_camera": schema.transform_to_json(laser_to_camera),
        "gravity": [float(g) for g in gravity],
        "provenance": provenance,
    }


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
