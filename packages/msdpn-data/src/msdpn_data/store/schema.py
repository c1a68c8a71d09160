"""The store schema: names, encodings and checksums shared by the writer, reader and verifier.

docs/store.md is the human-readable form of this module; keep the two in step. The depth
encoding's definition and decoding are one level down, in :mod:`msdpn_data.depth_encoding`, so
that reading depth needs no store.
"""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan, valid_ranges
from msdpn_core.transform import RigidTransform

from msdpn_data.store.errors import StoreError

FORMAT = "msdpn-store"
SCHEMA_VERSION = 1

#: Root attribute: the valid-beam count below which a frame's scan is flagged (0 flags none).
MIN_VALID_BEAMS = "min_valid_beams"
#: Per-frame ``(n,)`` uint8 array of flag bits, computed from the scans and ``MIN_VALID_BEAMS``.
FLAGS = "flags"
#: Flag bit: the scan has fewer than ``min_valid_beams`` valid beams.
FEW_VALID_BEAMS = 1
#: Columns of ``checksum``: CRC-32 of each part of a frame.
CHECKSUM_PARTS = ("rgb", "depth", "scan", "meta")
#: The dtype of :class:`ArraySpec` that stands for the store's depth encoding (uint16 or uint32).
DEPTH_DTYPE = "depth_encoding"
#: The most bytes one frame of a per-frame array may declare: a 16384x16384 uint32 depth image.
#: More is a crafted or broken store, refused before a frame's buffer is allocated.
MAX_FRAME_BYTES = 2**30


@dataclass(frozen=True)
class ArraySpec:
    """The layout of one array of a sequence group, which a store's reader checks at open.

    Attributes:
        shape: each dimension is ``"n"`` (the sequence's ``num_frames``), ``"n+1"``, ``"H"`` or
            ``"W"`` (its camera's height and width), a fixed size, or ``None``: any size (the
            scan's widest beam count, the keys' bytes).
        dtype: a numpy dtype name, or :data:`DEPTH_DTYPE`.
        per_frame: chunked one frame per chunk and read a frame at a time (else one chunk,
            read whole at open).
        optional: a store may lack the array (one added to the schema after stores exist).
    """

    shape: tuple[str | int | None, ...]
    dtype: str
    per_frame: bool = False
    optional: bool = False

    def expected(self, n: int, height: int, width: int) -> tuple[int | None, ...]:
        """The shape of the array in a sequence of ``n`` frames of ``height`` x ``width``."""
        sizes = {"n": n, "n+1": n + 1, "H": height, "W": width}
        return tuple(sizes[d] if isinstance(d, str) else d for d in self.shape)


#: Optional sequence attribute: the sequence's frames also hold a multi-line LiDAR's depth image,
#: its keys are :data:`LIDAR_KEYS` (docs/store.md, "A multi-line LiDAR").
LIDAR = "lidar"
LIDAR_KEYS = ("lasers", "rings", "lidar_to_camera", "slice", "source")
#: How a sequence with a LiDAR derived its 2D scan: the true ring nearest the slice plane, or the
#: LiDAR's pixels back-projected and binned by pitch.
LIDAR_SLICES = ("rings", "pitch-bins")
#: Per-frame arrays of such a sequence: the depth image (the store's depth encoding) and, where
#: ``rings`` is true, each pixel's ring (uint8; ``msdpn_core.lines.NO_RING`` where none).
LIDAR_DEPTH, LIDAR_RING = "lidar_depth", "lidar_ring"
#: Its per-frame metadata array: ``(n,)`` uint32 CRC-32 of the depth integers, then the rings.
LIDAR_CHECKSUM = "lidar_checksum"

#: Every array of a sequence group, by name: a new array is one more entry.
ARRAYS: dict[str, ArraySpec] = {
    "rgb": ArraySpec(("n", "H", "W", 3), "uint8", per_frame=True),
    "depth": ArraySpec(("n", "H", "W"), DEPTH_DTYPE, per_frame=True),
    "scan_ranges": ArraySpec(("n", None), "float32", per_frame=True),
    "scan_beams": ArraySpec(("n",), "int32"),
    "scan_params": ArraySpec(("n", 4), "float64"),
    "timestamp": ArraySpec(("n",), "float64"),
    "split": ArraySpec(("n",), "uint8"),
    "key_offsets": ArraySpec(("n+1",), "int64"),
    "key_utf8": ArraySpec((None,), "uint8"),
    "checksum": ArraySpec(("n", len(CHECKSUM_PARTS)), "uint32"),
    FLAGS: ArraySpec(("n",), "uint8"),
    # a sequence with a LiDAR (its ``lidar`` attribute) has these; the reader requires them then
    LIDAR_DEPTH: ArraySpec(("n", "H", "W"), DEPTH_DTYPE, per_frame=True, optional=True),
    LIDAR_RING: ArraySpec(("n", "H", "W"), "uint8", per_frame=True, optional=True),
    LIDAR_CHECKSUM: ArraySpec(("n",), "uint32", optional=True),
}
#: Per-frame arrays every sequence group has, chunked one frame per chunk.
FRAME_ARRAYS = tuple(name for name, spec in ARRAYS.items() if spec.per_frame and not spec.optional)
#: Per-frame metadata arrays every sequence group has, one chunk each (read whole at open).
META_ARRAYS = tuple(name for name, spec in ARRAYS.items() if not spec.per_frame and not spec.optional)
#: Root attributes every store has.
ROOT_ATTRS = (
    "format", "schema_version", "dataset", "depth_units", "depth_range", "depth_encoding",
    "command", "options", MIN_VALID_BEAMS, "sequences", "splits", "summary", "writer", "complete",
)
SEQUENCE_ATTRS = ("camera", "laser_to_camera", "gravity", "provenance", "num_frames")


def canonical_json(value: Any) -> str:
    """JSON with sorted keys and no spaces: equal values give equal bytes."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def normalise_json(value: Any, what: str) -> Any:
    """``value`` as plain JSON types (tuples become lists); raises StoreError if it is not JSON."""
    try:
        return json.loads(canonical_json(value))
    except (TypeError, ValueError) as exc:
        raise StoreError(f"{what} must be JSON-serialisable: {exc}") from None


def encode_depth(depth: np.ndarray, encoding: dict[str, Any], where: str) -> np.ndarray:
    """Metres ``(H, W)`` -> integer millimetres ``(H, W)``; NaN/inf and 0 mean no value.

    Raises StoreError naming ``where`` for negative depth or depth the dtype cannot hold.
    """
    d = np.asarray(depth, dtype=np.float64)
    d = np.where(np.isfinite(d), d, 0.0)
    if d.size and d.min() < 0:
        raise StoreError(f"{where}: depth has negative values (min {d.min():.3f} m)")
    mm = np.rint(d * 1000.0)
    dtype = np.dtype(encoding["dtype"])
    top = np.iinfo(dtype).max
    if mm.size and mm.max() > top:
        raise StoreError(
            f"{where}: depth {mm.max() / 1000:.3f} m exceeds the {dtype.name} millimetre "
            f"encoding (max {top / 1000:.3f} m); give a depth_range above 65.535 m for uint32"
        )
    return mm.astype(dtype)


def camera_to_json(camera: PinholeCamera) -> dict[str, Any]:
    return {
        "fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy,
        "skew": camera.skew, "width": camera.width, "height": camera.height,
    }


def camera_from_json(value: dict[str, Any]) -> PinholeCamera:
    return PinholeCamera(**value)


def transform_to_json(t: RigidTransform) -> list[list[float]]:
    return t.matrix.tolist()


def transform_from_json(value: list[list[float]]) -> RigidTransform:
    return RigidTransform.from_matrix(np.asarray(value, dtype=np.float64))


def check_gravity(gravity: Any, where: str) -> list[float]:
    """A unit 3-vector (laser frame, pointing down) as a list; normalised, else StoreError."""
    g = np.asarray(gravity, dtype=np.float64).reshape(-1)
    norm = float(np.linalg.norm(g)) if g.size == 3 else 0.0
    if g.size != 3 or not np.all(np.isfinite(g)) or norm < 1e-9:
        raise StoreError(f"{where}: gravity must be a non-zero 3-vector, got {gravity!r}")
    return (g / norm).tolist()


def check_name(name: Any, what: str) -> str:
    """A sequence name usable as an HDF5 and zarr node name."""
    if not isinstance(name, str) or not name or "/" in name or name.startswith((".", "__")):
        raise StoreError(
            f"{what} {name!r} is not a valid name: it must be a non-empty string without '/' "
            f"that does not start with '.' or '__'"
        )
    return name


def scan_params(scan: LaserScan) -> np.ndarray:
    """``(4,)`` float64 ``[angle_min, angle_increment, range_min, range_max]``."""
    return np.array(
        [scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max], dtype=np.float64
    )


def scan_from_arrays(ranges: np.ndarray, beams: int, params: np.ndarray) -> LaserScan:
    """Rebuild a LaserScan from a stored row: ``ranges[:beams]`` and the 4 parameters."""
    return LaserScan(ranges[:beams], float(params[0]), float(params[1]), float(params[2]),
                     float(params[3]))


def valid_beams(ranges: np.ndarray, beams: np.ndarray, params: np.ndarray) -> np.ndarray:
    """``(k,)`` int64 valid beams of ``k`` stored scans (``LaserScan.valid`` of each):
    ``ranges`` ``(k, B)``, ``beams`` ``(k,)``, ``params`` ``(k, 4)``."""
    ranges, beams, params = np.asarray(ranges), np.asarray(beams), np.asarray(params)
    stored = np.arange(ranges.shape[1]) < beams[:, None]  # the rest of a row is padding
    valid = valid_ranges(ranges, params[:, 2:3], params[:, 3:4]) & stored
    return valid.sum(axis=1, dtype=np.int64)


def frame_flags(valid: np.ndarray, min_valid_beams: int) -> np.ndarray:
    """``(k,)`` uint8 flags of frames whose scans have ``valid`` ``(k,)`` valid beams."""
    return np.where(np.asarray(valid) < min_valid_beams, FEW_VALID_BEAMS, 0).astype(np.uint8)


def _crc(*parts: np.ndarray | bytes) -> int:
    c = 0
    for p in parts:
        c = zlib.crc32(p if isinstance(p, bytes) else np.ascontiguousarray(p).view(np.uint8), c)
    return c


def meta_bytes(timestamp: float, split: str, key: str) -> bytes:
    return np.float64(timestamp).tobytes() + split.encode() + b"\0" + key.encode()


def frame_checksum(
    rgb: np.ndarray, depth_mm: np.ndarray, ranges: np.ndarray, params: np.ndarray,
    timestamp: float, split: str, key: str,
) -> np.ndarray:
    """``(4,)`` uint32 CRC-32 of the rgb bytes, the depth millimetres, the scan (its beams and
    4 float64 parameters) and the metadata (float64 timestamp, split, key), in ``CHECKSUM_PARTS``
    order. ``ranges`` is the scan's own beams, without padding."""
    return np.array(
        [
            _crc(rgb), _crc(depth_mm),
            _crc(np.asarray(ranges, np.float32), np.asarray(params, np.float64)),
            _crc(meta_bytes(timestamp, split, key)),
        ],
        dtype=np.uint32,
    )


def check_lidar(value: Any, where: str) -> dict[str, Any] | None:
    """A sequence's ``lidar`` attribute (:data:`LIDAR_KEYS`) as JSON, or ``None``; else StoreError."""
    if value is None:
        return None
    if not isinstance(value, dict) or sorted(value) != sorted(LIDAR_KEYS):
        raise StoreError(f"{where}: lidar must be a mapping of {', '.join(LIDAR_KEYS)}, got {value!r}")
    lasers, matrix = value["lasers"], value["lidar_to_camera"]
    if not isinstance(lasers, int) or not 1 <= lasers < 255:
        raise StoreError(f"{where}: lidar lasers must be an integer 1..254, got {lasers!r}")
    if not isinstance(value["rings"], bool) or value["slice"] not in LIDAR_SLICES:
        raise StoreError(f"{where}: lidar rings must be true or false and slice one of "
                         f"{', '.join(LIDAR_SLICES)}, got {value['rings']!r}, {value['slice']!r}")
    if matrix is not None:
        matrix = transform_to_json(matrix if isinstance(matrix, RigidTransform)
                                   else transform_from_json(matrix))
    return normalise_json(value | {"lidar_to_camera": matrix}, f"{where}: lidar")


def lidar_checksum(depth_mm: np.ndarray, ring: np.ndarray | None) -> np.uint32:
    """CRC-32 of one frame's LiDAR: its depth integers, then its ring bytes (if any)."""
    return np.uint32(_crc(depth_mm) if ring is None else _crc(depth_mm, ring))


def mismatched_parts(
    stored: np.ndarray, rgb: np.ndarray, depth_mm: np.ndarray, ranges: np.ndarray,
    params: np.ndarray, timestamp: float, split: str, key: str,
) -> list[str]:
    """The parts (``CHECKSUM_PARTS``) of a frame whose CRC differs from ``stored`` ``(4,)``, the
    frame's row of ``checksum``; the arguments after it are :func:`frame_checksum`'s."""
    got = frame_checksum(rgb, depth_mm, ranges, params, timestamp, split, key)
    return [part for part, a, b in zip(CHECKSUM_PARTS, stored, got, strict=True) if a != b]


@dataclass(frozen=True)
class SequenceInfo:
    """What the store holds about one sequence (the attributes of its group)."""

    name: str
    camera: PinholeCamera
    laser_to_camera: RigidTransform
    gravity: tuple[float, float, float]
    provenance: dict[str, Any]
    num_frames: int
    #: The ``lidar`` attribute (:data:`LIDAR_KEYS`), ``None`` for a sequence without a LiDAR.
    lidar: dict[str, Any] | None = None

    @property
    def lidar_to_camera(self) -> RigidTransform | None:
        """The LiDAR's extrinsics, where the sequence has a LiDAR and they are known."""
        matrix = (self.lidar or {}).get("lidar_to_camera")
        return None if matrix is None else transform_from_json(matrix)

    @classmethod
    def from_attrs(cls, name: str, attrs: dict[str, Any]) -> SequenceInfo:
        n = attrs["num_frames"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ValueError(f"num_frames {n!r} is not a frame count")
        return cls(
            name=name,
            camera=camera_from_json(attrs["camera"]),
            laser_to_camera=transform_from_json(attrs["laser_to_camera"]),
            gravity=tuple(float(g) for g in attrs["gravity"]),  # type: ignore[arg-type]
            provenance=attrs["provenance"],
            num_frames=n,
            lidar=attrs.get(LIDAR),
        )


def is_finite_number(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False
