"""Reading a store: :func:`open_store` and the :class:`Store` it returns.

A Store holds only the path and the small per-frame metadata (read in bulk at open); the file
handle is opened lazily in each process, so a Store pickled into DataLoader workers (or inherited
through ``fork``) gives each worker its own handle.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import one_line
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

from msdpn_data.depth_encoding import decode_depth
from msdpn_data.store import backends, layout, schema, sidecar
from msdpn_data.store.errors import StoreError, StoreIncompleteError

#: Fields :meth:`Store.read` can return.
FIELDS = ("rgb", "depth", "depth_mm", "scan", "camera", "laser_to_camera", "gravity", "timestamp",
          "split", "key", "sequence", "index", "lidar_depth", "lidar_ring")


@dataclass(frozen=True, eq=False)
class Frame:
    """One frame of a store.

    Attributes:
        rgb: ``(H, W, 3)`` uint8.
        depth: ``(H, W)`` float32 metres, 0 = no ground truth.
        scan: the raw 2D scan.
        camera: intrinsics and image size of the frame's sequence.
        laser_to_camera: maps laser-frame points into the camera frame.
        gravity: ``(3,)`` unit vector in the laser frame, pointing down.
        timestamp: seconds.
        sequence, split, key: names; ``index``: position in the store.
        lidar_depth: ``(H, W)`` float32 metres, the multi-line LiDAR's depth image (0 = no point),
            in a sequence with a LiDAR (``SequenceInfo.lidar``), else ``None``.
        lidar_ring: ``(H, W)`` uint8, each pixel's ring (``msdpn_core.lines.NO_RING``: none), where
            the LiDAR's rings are known, else ``None``.
    """

    index: int
    sequence: str
    key: str
    split: str
    timestamp: float
    rgb: np.ndarray
    depth: np.ndarray
    scan: LaserScan
    camera: PinholeCamera
    laser_to_camera: RigidTransform
    gravity: np.ndarray
    lidar_depth: np.ndarray | None = None
    lidar_ring: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class FrameTable:
    """Per-frame metadata of the whole store, ``(N,)`` arrays in frame order."""

    sequence: np.ndarray  # object array of names
    split: np.ndarray  # object array of names
    timestamp: np.ndarray  # float64 seconds
    key: np.ndarray  # object array of keys
    sequence_index: np.ndarray  # int32: position in Store.sequences
    local_index: np.ndarray  # int64: position within the sequence
    flags: np.ndarray  # uint8 flag bits (schema.FEW_VALID_BEAMS)


@dataclass(frozen=True, eq=False)
class _SeqMeta:
    group: str
    beams: np.ndarray  # (n,) int32
    params: np.ndarray  # (n, 4) float64
    checksum: np.ndarray  # (n, 4) uint32
    lidar_checksum: np.ndarray | None  # (n,) uint32 where the sequence has a LiDAR


class Store:
    """A complete store opened for reading. ``len()``, ``store[i]`` and iteration give Frames."""

    def __init__(self, path: Path, backend: str) -> None:
        self.path = path
        self.backend = backend
        self._handle: backends.ReadHandle | None = None
        self._pid = -1
        self._load()

    # ------------------------------------------------------------ metadata

    def _load(self) -> None:
        h = self._reader()
        h.check_layout()
        root = h.attrs("")
        if root.get("format") == f'"{schema.FORMAT}"':  # the JSON text of the earlier layout
            raise StoreError(f"{self.path}: written by an earlier msdpn-data 0.1, whose HDF5 attributes "
                             f"were JSON text; convert the data again")
        if root.get("format") != schema.FORMAT:
            raise StoreError(f"{self.path}: not an msdpn store (no format attribute "
                             f"{schema.FORMAT!r}; a foreign {self.backend} file?)")
        version = root.get("schema_version")
        if version != schema.SCHEMA_VERSION:
            raise StoreError(f"{self.path}: schema version {version!r}; this msdpn-data reads "
                             f"version {schema.SCHEMA_VERSION}: convert the data again")
        missing = [k for k in schema.ROOT_ATTRS if k not in root]
        if missing:
            raise StoreError(f"{self.path}: missing root attributes {', '.join(missing)}")
        if root["complete"] is not True:
            raise StoreIncompleteError(f"{self.path}: incomplete store (never finished); "
                                       f"resume it with: {root['command']}")
        encoding = root["depth_encoding"]
        depth_dtype = encoding.get("dtype") if isinstance(encoding, dict) else None
        if depth_dtype not in ("uint16", "uint32"):
            raise StoreError(f"{self.path}: depth_encoding {encoding!r} has no dtype uint16 or uint32")
        if not isinstance(root["sequences"], list):
            raise StoreError(f"{self.path}: the root attribute sequences is not a list of names")
        self.attrs_all: dict[str, Any] = root
        self.attrs: dict[str, Any] = {
            "dataset": root["dataset"], "depth_units": root["depth_units"],
            "depth_range": tuple(root["depth_range"]), "schema_version": version,
            "depth_encoding": root["depth_encoding"], "min_valid_beams": root[schema.MIN_VALID_BEAMS],
        }
        self.split_names: list[str] = list(root["splits"])
        self.sequences: dict[str, schema.SequenceInfo] = {}
        self._meta: list[_SeqMeta] = []
        seq_idx, local, stamps, codes, keys, flags = [], [], [], [], [], []
        for s, name in enumerate(root["sequences"]):
            schema.check_name(name, f"{self.path}: sequence name")  # the writer's rule
            if name in self.sequences:
                raise StoreError(f"{self.path}: sequence {name} is listed twice")
            group = f"sequences/{name}"
            where = f"{self.path}: sequence {name}"
            try:
                info = schema.SequenceInfo.from_attrs(name, h.attrs(group))
            except (KeyError, TypeError, ValueError, OSError) as exc:
                raise StoreError(f"{where}: missing or unreadable ({one_line(exc, with_type=True)})") from None
            n = info.num_frames
            layout.check_arrays(h, group, where, n, info.camera.height, info.camera.width, depth_dtype)
            layout.check_lidar_arrays(h, group, where, info.lidar)
            meta = schema.META_ARRAYS + ((schema.LIDAR_CHECKSUM,) if info.lidar is not None else ())
            try:
                arrays = {a: h.read(f"{group}/{a}") for a in meta if h.has(f"{group}/{a}")}
            except (KeyError, TypeError, ValueError, OSError) as exc:
                raise StoreError(f"{where}: unreadable ({one_line(exc, with_type=True)})") from None
            self.sequences[name] = info
            keys.extend(layout.frame_keys(arrays["key_offsets"], arrays["key_utf8"].tobytes(), where))
            self._meta.append(_SeqMeta(group, arrays["scan_beams"], arrays["scan_params"], arrays["checksum"],
                                       arrays.get(schema.LIDAR_CHECKSUM)))
            seq_idx.append(np.full(n, s, np.int32))
            local.append(np.arange(n, dtype=np.int64))
            stamps.append(arrays["timestamp"])
            codes.append(arrays["split"])
            flags.append(arrays[schema.FLAGS])
        names = np.array(list(self.sequences), dtype=object)
        splits = np.array(self.split_names, dtype=object)
        sidx = np.concatenate(seq_idx) if seq_idx else np.zeros(0, np.int32)
        code = np.concatenate(codes) if codes else np.zeros(0, np.uint8)
        if code.size and code.max() >= len(splits):
            raise StoreError(f"{self.path}: split codes exceed the {len(splits)} split names")
        self.table = FrameTable(
            sequence=names[sidx] if names.size else np.zeros(0, object),
            split=splits[code] if splits.size else np.zeros(0, object),
            timestamp=np.concatenate(stamps) if stamps else np.zeros(0),
            key=np.array(keys, dtype=object),
            sequence_index=sidx,
            local_index=np.concatenate(local) if local else np.zeros(0, np.int64),
            flags=np.concatenate(flags) if flags else np.zeros(0, np.uint8),
        )
        self._seq_list = list(self.sequences.values())

    # ------------------------------------------------------------ handles

    def _reader(self) -> backends.ReadHandle:
        if self._handle is None or self._pid != os.getpid():
            self._handle = backends.open_reader(self.path, self.backend)
            self._pid = os.getpid()
        return self._handle

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_handle"], state["_pid"] = None, -1
        return state

    def close(self) -> None:
        if self._handle is not None and self._pid == os.getpid():
            self._handle.close()
        self._handle = None

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ access

    def __len__(self) -> int:
        return int(self.table.key.size)

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, index: int) -> Frame:
        d = self.read(index, FIELDS)
        return Frame(**{k: v for k, v in d.items() if k != "depth_mm"})

    def _index(self, index: Any) -> int:
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise TypeError(f"store indices must be integers, got {type(index).__name__}")
        n = len(self)
        i = int(index) + n if index < 0 else int(index)
        if not 0 <= i < n:
            raise IndexError(f"{self.path}: frame index {index} out of range for {n} frames")
        return i

    def locate(self, index: int) -> tuple[str, int]:
        """``(sequence name, index within the sequence)`` of a frame."""
        i = self._index(index)
        return self._seq_list[self.table.sequence_index[i]].name, int(self.table.local_index[i])

    def read(self, index: int, fields: Sequence[str] = ("rgb", "depth", "scan")) -> dict[str, Any]:
        """Read only ``fields`` of frame ``index`` (see ``FIELDS``); what a loader needs, fast.

        ``depth`` is ``(H, W)`` float32 metres; ``depth_mm`` the stored integer millimetres.
        """
        i = self._index(index)
        s = int(self.table.sequence_index[i])
        j = int(self.table.local_index[i])
        info, meta = self._seq_list[s], self._meta[s]
        out: dict[str, Any] = {}
        for f in fields:
            if f == "rgb":
                out[f] = self._frame_array(meta.group, "rgb", j, i)
            elif f in ("depth", "depth_mm"):
                mm = out.get("depth_mm")
                if mm is None:
                    mm = self._frame_array(meta.group, "depth", j, i)
                    if "depth_mm" in fields:
                        out["depth_mm"] = mm
                if f == "depth":
                    out[f] = decode_depth(mm)
            elif f == "scan":
                ranges = self._frame_array(meta.group, "scan_ranges", j, i)
                try:
                    out[f] = schema.scan_from_arrays(ranges, int(meta.beams[j]), meta.params[j])
                except Exception as exc:
                    raise StoreError(f"{self.path}: frame {i} ({info.name}/{self.table.key[i]}): "
                                     f"bad scan: {exc}") from None
            elif f == "camera":
                out[f] = info.camera
            elif f == "laser_to_camera":
                out[f] = info.laser_to_camera
            elif f == "gravity":
                out[f] = np.array(info.gravity)
            elif f == "timestamp":
                out[f] = float(self.table.timestamp[i])
            elif f == "split":
                out[f] = self.table.split[i]
            elif f == "key":
                out[f] = self.table.key[i]
            elif f == "sequence":
                out[f] = info.name
            elif f == "index":
                out[f] = i
            elif f in ("lidar_depth", "lidar_ring"):
                out[f] = self._lidar(meta.group, info, f, j, i)
            else:
                raise KeyError(f"unknown frame field {f!r}; known: {', '.join(FIELDS)}")
        return out

    def _lidar(self, group: str, info: schema.SequenceInfo, name: str, j: int, i: int) -> np.ndarray | None:
        """Frame ``i``'s LiDAR depth (metres) or rings, ``None`` where its sequence has none."""
        if info.lidar is None or (name == schema.LIDAR_RING and not info.lidar["rings"]):
            return None
        array = self._frame_array(group, name, j, i)
        return decode_depth(array) if name == schema.LIDAR_DEPTH else array

    def _frame_array(self, group: str, name: str, j: int, i: int) -> np.ndarray:
        try:
            return self._reader().frame(f"{group}/{name}", j)
        except StoreError:
            raise
        except Exception as exc:  # h5py/zarr/blosc errors on damaged chunks
            raise StoreError(f"{self.path}: frame {i} ({self.table.sequence[i]}/{self.table.key[i]}): "
                             f"cannot read {name}: {one_line(exc)}") from None

    def indices(self, split: str | None = None, sequence: str | None = None) -> np.ndarray:
        """``(M,)`` int64 indices of the frames of ``split`` and/or ``sequence``, in order."""
        keep = np.ones(len(self), bool)
        if split is not None:
            keep &= self.table.split == split
        if sequence is not None:
            keep &= self.table.sequence == sequence
        return np.flatnonzero(keep)

    def keys_of(self, sequence: str) -> list[str]:
        """The frame keys of ``sequence``, in order."""
        return list(self.table.key[self.table.sequence == sequence])

    def checksums(self, sequence: str) -> np.ndarray:
        """``(n, 4)`` uint32 checksums stored for ``sequence`` (``schema.CHECKSUM_PARTS``)."""
        return self._meta[list(self.sequences).index(sequence)].checksum

    def lidar_checksums(self, sequence: str) -> np.ndarray | None:
        """``(n,)`` uint32 LiDAR checksums stored for ``sequence``, ``None`` without a LiDAR."""
        return self._meta[list(self.sequences).index(sequence)].lidar_checksum

    def scan_meta(self, sequence: str) -> tuple[np.ndarray, np.ndarray]:
        """``(n,)`` beam counts and ``(n, 4)`` scan parameters of ``sequence``."""
        m = self._meta[list(self.sequences).index(sequence)]
        return m.beams, m.params

    def __repr__(self) -> str:
        return (f"Store({str(self.path)!r}, backend={self.backend!r}, dataset="
                f"{self.attrs['dataset']!r}, frames={len(self)}, sequences={len(self.sequences)})")


def open_store(path: str | Path, *, backend: str | None = None) -> Store:
    """Open a complete store for reading.

    Raises:
        StoreIncompleteError: the conversion never finished; the message names the command.
        StoreError: missing, truncated or foreign file, or another schema version.
    """
    path = Path(path)
    if not path.exists():
        partial = sidecar.partial_dir(path)
        if (partial / sidecar.MANIFEST).exists():
            command = sidecar.read_manifest(partial).get("command", "the converter's command")
            raise StoreIncompleteError(
                f"{path}: incomplete store: its conversion never finished (work so far is in "
                f"{partial}); resume it with: {command}"
            )
        if partial.is_dir():
            raise StoreIncompleteError(
                f"{path}: incomplete store: its conversion was interrupted before it recorded its "
                f"settings ({partial} exists); re-run the conversion"
            )
        raise StoreError(f"{path}: no such store")
    return Store(path, backends.backend_for(path, backend))
