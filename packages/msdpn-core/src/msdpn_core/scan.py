"""2D laser scans with ROS ``sensor_msgs/LaserScan`` semantics.

Beam ``i`` points at ``angle_min + i * angle_increment`` radians, counter-clockwise about the
laser's +z axis, measured from +x (REP-103: x forward, y left, z up).

"No return" has many spellings, because drivers differ: REP-117 uses NaN and +/-inf, real Hokuyo
bags use 0.0, simulators use ``range_max``. All of them, and anything outside
``[range_min, range_max)``, count as invalid here.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from msdpn_core.errors import GeometryError


@dataclass(frozen=True, eq=False)
class LaserScan:
    """One 2D scan.

    Attributes:
        ranges: ``(N,)`` float32 ranges in metres; invalid values mean "no return".
        angle_min: angle of beam 0, radians.
        angle_increment: angle between consecutive beams, radians (non-zero; may be negative).
        range_min: smallest valid range, metres.
        range_max: largest range the sensor reports; a reading ``>= range_max`` is no return.
    """

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float = 0.0
    range_max: float = float("inf")

    def __post_init__(self) -> None:
        r = (
            np.array(self.ranges, dtype=np.float32).reshape(-1)
            if np.ndim(self.ranges) <= 1
            else None
        )
        if r is None:
            raise GeometryError(
                f"scan ranges must be one-dimensional, got shape {np.shape(self.ranges)}"
            )
        if r.size == 0:
            raise GeometryError("scan has no beams")
        for name in ("angle_min", "angle_increment", "range_min"):
            if not np.isfinite(getattr(self, name)):
                raise GeometryError(f"scan {name} must be finite, got {getattr(self, name)}")
        if self.angle_increment == 0:
            raise GeometryError("scan angle_increment must be non-zero")
        if not (self.range_min >= 0) or not (self.range_max > self.range_min):
            raise GeometryError(
                f"scan range limits must satisfy 0 <= range_min < range_max, "
                f"got [{self.range_min}, {self.range_max}]"
            )
        r.setflags(write=False)
        object.__setattr__(self, "ranges", r)
        for name in ("angle_min", "angle_increment", "range_min", "range_max"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def __len__(self) -> int:
        return int(self.ranges.size)

    @property
    def angles(self) -> np.ndarray:
        """``(N,)`` float64 beam angles, radians."""
        return self.angle_min + np.arange(self.ranges.size) * self.angle_increment

    @property
    def angle_max(self) -> float:
        """Angle of the last beam, radians."""
        return self.angle_min + (self.ranges.size - 1) * self.angle_increment

    @cached_property
    def valid(self) -> np.ndarray:
        """``(N,)`` bool, read-only: the beams with a usable return. Computed once: projection,
        ``ref-d`` and dropout all ask for it."""
        valid = valid_ranges(self.ranges, self.range_min, self.range_max)
        valid.setflags(write=False)
        return valid

    def points(self, *, keep_invalid: bool = False) -> np.ndarray:
        """Scan points in the laser frame (z = 0).

        Args:
            keep_invalid: keep one row per beam, with ``nan`` for beams without a return.

        Returns:
            ``(M, 3)`` float64 points in metres: only valid beams (``M <= N``), or all beams.
        """
        cos, sin = beam_directions(self.angle_min, self.angle_increment, self.ranges.size)
        valid = self.valid
        r = np.where(valid, self.ranges, np.nan).astype(np.float64)
        pts = np.empty((r.size, 3))
        np.multiply(r, cos, out=pts[:, 0])
        np.multiply(r, sin, out=pts[:, 1])
        np.multiply(r, 0.0, out=pts[:, 2])  # z: 0, or nan with r
        return pts if keep_invalid else pts[valid]

    def with_ranges(self, ranges: np.ndarray) -> LaserScan:
        """The same scan geometry with other ranges (same length)."""
        ranges = np.asarray(ranges)
        if ranges.shape != self.ranges.shape:
            raise GeometryError(
                f"ranges shape {ranges.shape} does not match the scan's {self.ranges.shape}"
            )
        return LaserScan(
            ranges, self.angle_min, self.angle_increment, self.range_min, self.range_max
        )

    def masked(self, keep: np.ndarray) -> LaserScan:
        """Beams where ``keep`` is False become no-returns (NaN); the beam layout is kept."""
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != self.ranges.shape:
            raise GeometryError(
                f"mask shape {keep.shape} does not match the scan's {self.ranges.shape}"
            )
        return self.with_ranges(np.where(keep, self.ranges, np.float32(np.nan)))

    def mirrored(self) -> LaserScan:
        """The scan seen in a mirror through the laser's x-z plane (y -> -y).

        Beam angles negate; the beams are reversed so that the increment keeps its sign.
        """
        return LaserScan(
            self.ranges[::-1].copy(),
            -self.angle_max,
            self.angle_increment,
            self.range_min,
            self.range_max,
        )


def valid_ranges(ranges: np.ndarray, range_min: float, range_max: float) -> np.ndarray:
    """``ranges`` (any shape) -> bool of the same shape: finite, positive and within
    ``[range_min, range_max)``, i.e. :attr:`LaserScan.valid` for a scan or a stack of scans."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(ranges) & (ranges > 0) & (ranges >= range_min) & (ranges < range_max)


@lru_cache(maxsize=8)
def beam_directions(angle_min: float, angle_increment: float, n: int) -> tuple[np.ndarray, ...]:
    """``cos`` and ``sin`` of the ``n`` beam angles, ``(n,)`` each, read-only. Cached: a sensor's
    beam layout is the same in every scan it takes."""
    a = angle_min + np.arange(n) * angle_increment
    out = (np.cos(a), np.sin(a))
    for x in out:
        x.setflags(write=False)
    return out
