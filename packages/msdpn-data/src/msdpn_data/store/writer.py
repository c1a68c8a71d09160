"""The one writer every converter uses: append-only, resumable, safe against ``kill -9``.

Frames are buffered and committed in batches to the sidecar ``PATH.partial/`` (see
:mod:`msdpn_data.store.sidecar`); nothing is written at ``PATH`` until the ``with`` block ends
without an exception. Then the store is assembled under a temporary name inside the sidecar and
renamed to ``PATH`` in one step, so ``PATH`` is either absent or a complete store. A re-run of the
same command finds the committed batches, answers ``has_frame`` from them and carries on.

Frames are checked, encoded and written into batch files by :class:`~msdpn_data.store.batching.
SequenceStager` s: the writer's own, one per sequence, or those it hands to worker processes
(:meth:`StoreWriter.stager`), whose batches it commits (:meth:`StoreWriter.commit`). What the
store is written with is a :class:`~msdpn_data.store.settings.WriterSettings`.

A full disk met anywhere (a batch, the manifest, the store being assembled, here or in a worker)
leaves the block as a :class:`~msdpn_core.errors.DiskFullError` that says what the store holds
so far and the command that resumes it; the committed batches are kept, the file whose write
failed is removed, and re-running the command once there is room carries on.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import disk_full_error
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

from msdpn_data.store import schema, sidecar
from msdpn_data.store.assemble import SequencePlan, StoreAssembler, remove
from msdpn_data.store.backends import BACKENDS, backend_for
from msdpn_data.store.batching import SequenceStager, StagedBatch
from msdpn_data.store.errors import StoreError, StoreIncompleteError
from msdpn_data.store.settings import RESUME_KEYS, WriterSettings
from msdpn_data.store.skips import SkipCounts

if TYPE_CHECKING:
    from msdpn_data.store.reader import Store

#: The ``writer`` root attribute of the stores this version writes.
WRITER = "msdpn-data 0.1.0"


@dataclass
class _Sequence:
    """A sequence of the store: its manifest entry (name, camera, laser_to_camera, gravity,
    provenance) and the keys of its frames written so far, committed or buffered."""

    entry: dict[str, Any]
    keys: set[str] = field(default_factory=set)


@dataclass
class _Buffer:
    """:meth:`StoreWriter.add_frame`'s stagers, one per sequence, and the sequence whose frames
    they buffer: a batch holds one sequence's run of frames."""

    stagers: dict[str, SequenceStager] = field(default_factory=dict)
    sequence: str | None = None


@dataclass
class _Assembly:
    """The store being assembled in the sidecar while the conversion goes on."""

    done: set[str] = field(default_factory=set)  # sequences that get no more frames (sequence_done)
    assembler: StoreAssembler | None = None  # PATH.partial/assembling.*: the sequences written so far
    written: int = 0  # how many sequences, in the store's order, it holds


class StoreWriter:
    """Writes one store. Create it with :meth:`StoreWriter.open` and use it as a context manager."""

    def __init__(self, path: Path, settings: WriterSettings, sequences: list[dict[str, Any]], *,
                 complete: Store | None = None) -> None:
        self.path = path
        self.settings = settings
        self.skips = SkipCounts()
        self._complete = complete  # the finished Store when PATH was already complete
        self._sequences = {s["name"]: _Sequence(s) for s in sequences}  # in the store's order
        self._batches: list[sidecar.BatchIndex] = []
        self._buffer = _Buffer()
        self._assembly = _Assembly()
        self._written = 0
        self._manifest_stale = False  # sequences added since the manifest was written
        self._closed = False
        self._lock: int | None = None  # the flock'd file descriptor of PATH.partial/lock
        if complete is not None:
            for name in complete.sequences:
                self._sequences[name].keys.update(complete.keys_of(name))
        else:
            self._batches = sidecar.list_batches(self.partial)
            for b in self._batches:
                if b.sequence not in self._sequences:
                    raise StoreError(f"{b.path}: batch of sequence {b.sequence!r}, which the manifest "
                                     f"does not list; delete {self.partial} to start over")
                self._sequences[b.sequence].keys.update(b.key)

    @property
    def partial(self) -> Path:
        """The sidecar directory ``PATH.partial/``."""
        return sidecar.partial_dir(self.path)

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
        settings = WriterSettings.checked(
            path, backend=backend_for(path, backend), dataset=dataset, depth_units=depth_units,
            depth_range=depth_range, command=command, options=options, min_valid_beams=min_valid_beams,
            batch_frames=batch_frames,
        )
        if path.exists():
            return cls._open_complete(path, settings)
        partial = sidecar.partial_dir(path)
        partial.mkdir(parents=True, exist_ok=True)
        lock = sidecar.lock(path)
        try:
            sequences: list[dict[str, Any]] = []
            if (partial / sidecar.MANIFEST).exists():
                previous = sidecar.read_manifest(partial)
                settings.check_resumes(path, previous, "the unfinished conversion in " + str(partial))
                # the store records the command that started it, and keeps its sequences' order
                settings, sequences = replace(settings, command=previous["command"]), previous["sequences"]
            sidecar.remove_stray_tmp(partial)
            writer = cls(path, settings, sequences)
            writer._write_manifest()
        except BaseException:
            os.close(lock)
            raise
        writer._lock = lock
        return writer

    @classmethod
    def _open_complete(cls, path: Path, settings: WriterSettings) -> StoreWriter:
        from msdpn_data.store.reader import open_store

        try:
            store = open_store(path)
        except StoreIncompleteError:
            raise
        except StoreError as exc:
            raise StoreError(f"{path} exists and is not a complete msdpn store ({exc}); "
                             f"move or delete it") from None
        previous = {k: store.attrs_all[k] for k in RESUME_KEYS if k != "backend"} | {"backend": store.backend}
        settings.check_resumes(path, previous, "the complete store")
        partial = sidecar.partial_dir(path)
        if partial.exists():  # killed after the final rename, before the clean-up
            shutil.rmtree(partial)
        sequences = [
            {"name": name, **_sequence_json(info.camera, info.laser_to_camera, info.gravity, info.provenance,
                                            info.lidar)}
            for name, info in store.sequences.items()
        ]
        return cls(path, settings, sequences, complete=store)

    def _write_manifest(self) -> None:
        sidecar.write_manifest(self.partial, self.settings.recorded()
                               | {"sequences": [s.entry for s in self._sequences.values()]})
        self._manifest_stale = False

    def _record_sequences(self) -> None:
        """Write the manifest if sequences were added since it was: before a batch of theirs is
        committed (a resumed run must know them), and at the end. Declaring a conversion's
        sequences so costs one manifest write (two fsyncs), not one each."""
        if self._manifest_stale:
            self._write_manifest()

    # ------------------------------------------------------------ context manager

    def __enter__(self) -> StoreWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is None:
            try:
                self.close()
            except Exception as failure:
                explained = self._explained(failure)
                if explained is failure:
                    raise
                raise explained from failure
            return
        try:
            self.close(complete=False)
        except Exception:  # the block's error is the one to report (a full disk fails both)
            pass
        explained = self._explained(exc)
        if explained is not exc:
            raise explained from exc

    def _explained(self, exc: BaseException) -> BaseException:
        """A full disk (``exc``, from any library) as a :class:`~msdpn_core.errors.DiskFullError`
        saying what the store holds so far and the command that resumes it; ``exc`` otherwise."""
        full = disk_full_error(exc)
        if full is None:
            return exc
        return full.adding(held=sidecar.held(self.partial, self._batches), resume=self.settings.command)

    # ------------------------------------------------------------ writing

    def add_sequence(
        self,
        name: str,
        *,
        camera: PinholeCamera,
        laser_to_camera: RigidTransform,
        gravity: tuple[float, float, float] = (0.0, 0.0, -1.0),
        provenance: dict[str, Any],
        lidar: dict[str, Any] | None = None,
    ) -> None:
        """Declare a sequence (idempotent for the same values; a resumed run repeats it).

        Args:
            name: the sequence (scene, drive) id; no ``/``.
            camera: intrinsics and the image size every frame of the sequence has.
            laser_to_camera: maps laser-frame points into the camera frame, metres.
            gravity: unit vector in the laser frame pointing down.
            provenance: JSON: source paths, tool version, options.
            lidar: the frames also hold a multi-line LiDAR's depth image: ``schema.LIDAR_KEYS``
                (docs/store.md, "A multi-line LiDAR"); ``None``: they do not.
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
            schema.check_lidar(lidar, f"{self.path}: sequence {name}"),
        )}
        known = self._sequences.get(name)
        if known is not None:
            if schema.canonical_json(known.entry) != schema.canonical_json(entry):
                changed = [k for k in [*entry, *(k for k in known.entry if k not in entry)]
                           if schema.canonical_json(entry.get(k)) != schema.canonical_json(known.entry.get(k))]
                raise StoreError(
                    f"{self.path}: sequence {name} was added before with another "
                    f"{', '.join(changed)}; a resumed conversion must repeat the same values"
                )
            return
        if self._complete is not None:
            raise StoreError(f"{self.path} is already complete without sequence {name}; "
                             f"delete it to convert again")
        self._sequences[name] = _Sequence(entry)
        self._manifest_stale = True

    def has_frame(self, sequence: str, key: str) -> bool:
        """Whether the frame ``key`` of ``sequence`` is already written (committed or buffered)."""
        known = self._sequences.get(sequence)
        return known is not None and key in known.keys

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
        lidar_depth: np.ndarray | None = None,
        lidar_ring: np.ndarray | None = None,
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
            lidar_depth: ``(H, W)`` metres, the LiDAR's depth image, in a sequence with ``lidar``.
            lidar_ring: ``(H, W)`` uint8, its pixels' rings, where that ``lidar`` has ``rings``.
        """
        self._check_open()
        if sequence not in self._sequences:
            raise StoreError(f"{self.path}: frame {sequence}/{key}: unknown sequence {sequence!r}; "
                             f"call add_sequence first")
        self._check_not_done(sequence)
        if self._buffer.sequence not in (None, sequence):
            self.flush()
        stager = self._buffer.stagers.get(sequence)
        if stager is None:
            stager = self._buffer.stagers[sequence] = self.stager(sequence)
        staged = stager.add_frame(key=key, rgb=rgb, depth=depth, scan=scan, timestamp=timestamp, split=split,
                                  lidar_depth=lidar_depth, lidar_ring=lidar_ring)
        self._buffer.sequence = sequence
        self._sequences[sequence].keys.add(key)
        self._written += 1
        if staged is not None:
            self._commit(staged)

    def stager(self, sequence: str) -> SequenceStager:
        """A new stager of ``sequence``'s frames, which another process may fill: it knows the
        frames already written, and its batches are committed with :meth:`commit`."""
        self._check_open()
        if sequence not in self._sequences:
            raise StoreError(f"{self.path}: unknown sequence {sequence!r}; call add_sequence first")
        seq = self._sequences[sequence]
        cam = seq.entry["camera"]
        return SequenceStager(self.path, sequence, size=(cam["height"], cam["width"]),
                              depth_encoding=self.settings.depth_encoding,
                              batch_frames=self.settings.batch_frames, known=seq.keys,
                              complete=self._complete is not None, lidar=seq.entry.get(schema.LIDAR))

    def commit(self, staged: StagedBatch) -> None:
        """Commit a batch that a :meth:`stager`'s stager wrote. The batches of a sequence must be
        committed in the order they were staged (that is the frames' order in the store)."""
        self._check_open()
        seq = self._sequences.get(staged.sequence)
        if seq is None:
            raise StoreError(f"{self.path}: batch of unknown sequence {staged.sequence!r}")
        self._check_not_done(staged.sequence)
        again = next((k for k in staged.key if k in seq.keys), None)
        if again is not None:
            raise StoreError(f"{self.path}: frame {staged.sequence}/{again}: already in the store")
        seq.keys.update(staged.key)
        self._written += len(staged.key)
        self._commit(staged)

    def _commit(self, staged: StagedBatch) -> None:
        self._record_sequences()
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
            self._assembly.done.add(sequence)
            self._assemble_ready()

    def _check_not_done(self, sequence: str) -> None:
        if sequence in self._assembly.done:
            raise StoreError(f"{self.path}: sequence {sequence} is done (sequence_done); "
                             f"it takes no more frames")

    def skip(self, reason: str, sequence: str | None = None) -> None:
        """Count one source frame that was not written, under ``reason`` (and ``sequence``'s)."""
        self.skips.add(str(reason), sequence)

    def summary(self) -> dict[str, Any]:
        """``{"written": frames added by this run, "frames": frames in the store,
        "skipped": {reason: count}}``."""
        total = sum(len(s.keys) for s in self._sequences.values())
        return {"written": self._written, "frames": total, "skipped": dict(sorted(self.skips.total.items()))}

    def flush(self) -> None:
        """Commit the frames :meth:`add_frame` buffered, one batch per sequence (atomic)."""
        for stager in self._buffer.stagers.values():
            staged = stager.flush()
            if staged is not None:
                self._commit(staged)
        self._buffer.sequence = None

    def close(self, *, complete: bool = True) -> None:
        """Commit what is buffered; with ``complete``, assemble the store at ``PATH``."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._complete is None:
                self.flush()
                self._record_sequences()
                if complete:
                    self._assemble()
            else:
                self._complete.close()
        finally:
            if self._assembly.assembler is not None:  # unfinished: the next run writes it again
                self._assembly.assembler.abandon()
            if self._lock is not None:
                os.close(self._lock)
                self._lock = None

    # ------------------------------------------------------------ assembling

    def _assemble_ready(self) -> None:
        """Write the done sequences that follow the ones written, in the store's order."""
        names, a = list(self._sequences), self._assembly
        while a.written < len(names) and names[a.written] in a.done:
            self.flush()  # add_frame's buffer may hold its last frames
            # made durable as it is written while other sequences are converted, so that the end
            # waits for the last one only; once all are done, the close's fsync is the one needed
            self._assembler().add(self._plan(names[a.written]), durable=len(a.done) < len(names))
            a.written += 1

    def _assembler(self) -> StoreAssembler:
        a = self._assembly
        if a.assembler is None:
            tmp = self._assembling_path()
            remove(tmp)  # left by a killed run
            a.assembler = StoreAssembler(tmp, self.settings.backend,
                                         depth_dtype=self.settings.depth_encoding["dtype"],
                                         min_valid_beams=self.settings.min_valid_beams)
        return a.assembler

    def _assembling_path(self) -> Path:
        return self.partial / ("assembling" + BACKENDS[self.settings.backend].suffix)

    def _assemble(self) -> None:
        names = list(self._sequences)
        splits = sorted({x for b in self._batches for x in b.split})
        if len(splits) > 255:
            raise StoreError(f"{self.path}: {len(splits)} distinct splits; at most 255 are supported")
        self._assembly.done.update(names)
        self._assemble_ready()
        summary = {"frames": sum(len(b.key) for b in self._batches)} | self.skips.summary(names)
        root = {k: v for k, v in self.settings.recorded().items() if k != "backend"}
        root |= {"sequences": names, "splits": splits, "summary": summary, "writer": WRITER}
        self._assembler().finish(root)
        self._assembly.assembler = None
        tmp = self._assembling_path()
        tmp.replace(self.path)
        sidecar.fsync_dir(self.path.parent)
        shutil.rmtree(self.partial)

    def _plan(self, name: str) -> SequencePlan:
        batches = [b for b in self._batches if b.sequence == name]
        entry = self._sequences[name].entry
        cam = entry["camera"]

        def blocks():  # noqa: ANN202 - a generator of FrameBlock
            for b in batches:
                yield sidecar.read_batch(b)

        return SequencePlan(
            name=name, attrs={k: v for k, v in entry.items() if k != "name"},
            num_frames=sum(len(b.key) for b in batches), height=cam["height"], width=cam["width"],
            beams_max=max((b.beams_max for b in batches), default=0), blocks=blocks,
        )

    def _check_open(self) -> None:
        if self._closed:
            raise StoreError(f"{self.path}: the writer is closed")


def _sequence_json(camera: PinholeCamera, laser_to_camera: RigidTransform, gravity: Any,
                   provenance: Any, lidar: dict[str, Any] | None = None) -> dict[str, Any]:
    """A sequence's attributes (``lidar`` only where it has one: other stores are as before)."""
    return {
        "camera": schema.camera_to_json(camera),
        "laser_to_camera": schema.transform_to_json(laser_to_camera),
        "gravity": [float(g) for g in gravity],
        "provenance": provenance,
    } | ({} if lidar is None else {schema.LIDAR: lidar})
