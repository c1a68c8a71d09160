"""Velodyne point clouds: reading KITTI and NCLT binaries, and simulating a 2D scan from them.

The simulated scan follows Liao et al. (ICRA 2017), which the MSDPN paper uses on KITTI: keep one
horizontal ring of the 3D cloud and resample it like a 2D laser. KITTI's ``.bin`` has no ring
field, but it stores a sweep laser by laser, so each ring is recovered from the order of the
points (:func:`find_rings`), not from their elevations, which real sweeps blur.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from msdpn_core.scan import LaserScan

from msdpn_data.files import (
    EmptyScanError,
    MissingSourceError,
    SourceFormatError,
    TruncatedFileError,
)

#: Bytes of one KITTI point: float32 x, y, z, reflectance (metres, metres, metres, [0, 1]).
KITTI_POINT_BYTES = 16
#: One NCLT velodyne_sync point: uint16 x, y, z, uint8 intensity, uint8 laser id (little-endian).
NCLT_POINT_DTYPE = np.dtype([("x", "<u2"), ("y", "<u2"), ("z", "<u2"), ("i", "u1"), ("l", "u1")])
#: NCLT's fixed-point scaling: metres = value * 0.005 - 100.
NCLT_SCALE, NCLT_OFFSET = 0.005, -100.0
#: A ring ends where the azimuth, counted from the seam, falls back by more than this (degrees).
#: Within a ring it falls back by at most 0.02 deg on real sweeps (a laser a few centimetres off
#: the spin axis cannot make it more than about 1 deg at 1.5 m), between rings by 320 deg or more.
RING_WRAP_DEG = 10.0
#: A ring's cone apex is fitted only when its far points' ranges spread (standard deviation) at
#: least this much, metres: over a narrower spread, as when a laser sees nothing but flat ground
#: at one distance, centimetres of elevation jitter would set the fitted slope.
APEX_MIN_SPREAD = 0.5


def read_kitti_velodyne(path: Path) -> np.ndarray:
    """Read a KITTI Velodyne scan.

    Returns:
        ``(N, 4)`` float32: x, y, z in metres (Velodyne frame: x forward, y left, z up) and
        reflectance.

    Raises:
        MissingSourceError: the file does not exist.
        TruncatedFileError: its size is not a multiple of 16 bytes.
        EmptyScanError: it holds no points.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingSourceError(path, "Velodyne scan not found")
    size = path.stat().st_size
    if size % KITTI_POINT_BYTES:
        raise TruncatedFileError(
            path, f"{size} bytes is not a multiple of {KITTI_POINT_BYTES} (float32 x, y, z, r)"
        )
    if size == 0:
        raise EmptyScanError(path, "Velodyne scan has no points")
    return np.fromfile(path, dtype="<f4").reshape(-1, 4)


def read_nclt_velodyne(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read an NCLT ``velodyne_sync/<utime>.bin`` scan (records ``<HHHBB``, 8 bytes each).

    Returns:
        ``points`` ``(N, 3)`` float64 metres in the frame the file stores (see the NCLT docs
        page), and ``laser_id`` ``(N,)`` uint8.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingSourceError(path, "velodyne_sync scan not found")
    size = path.stat().st_size
    if size % NCLT_POINT_DTYPE.itemsize:
        raise TruncatedFileError(
            path, f"{size} bytes is not a multiple of {NCLT_POINT_DTYPE.itemsize} (<HHHBB records)"
        )
    if size == 0:
        raise EmptyScanError(path, "velodyne_sync scan has no points")
    rec = np.fromfile(path, dtype=NCLT_POINT_DTYPE)
    xyz = np.stack([rec["x"], rec["y"], rec["z"]], axis=1).astype(np.float64)
    return xyz * NCLT_SCALE + NCLT_OFFSET, rec["l"].copy()


@dataclass(frozen=True)
class SliceConfig:
    """How a 2D scan is cut from a 3D cloud.

    Attributes:
        elevation_deg: the slice plane's elevation; the ring whose elevation is nearest is kept.
        resolution_deg: angular resolution of the simulated scan.
        fov_deg: field of view, centred on the laser's +x axis (360 = all around).
        seam_deg: the azimuth (``atan2(y, x)``, degrees) where the stored sweep starts each
            laser's revolution; KITTI's is 0 (straight ahead).
        lasers: the sensor's laser count (the HDL-64E's 64); a cloud that splits into more rings
            is not stored laser by laser.
        ring_min_range: only points farther than this (metres, horizontal) shape a ring's fit.
        height: the height (metres, sensor z) the rings' elevations are seen from and the laser
            frame is raised to. Each laser fires from its own point above (and ahead of) the
            origin, so its ring lies on a cone ``z = h + rho * tan(elevation)``; ``None`` sees
            each ring from its own apex ``h`` and raises the laser frame to the sliced laser's
            (:func:`estimate_ring_height`).
        range_max: the simulated sensor's largest range, metres.
    """

    elevation_deg: float = 0.0
    resolution_deg: float = 0.25
    fov_deg: float = 360.0
    seam_deg: float = 0.0
    lasers: int = 64
    ring_min_range: float = 4.0
    height: float | None = None
    range_max: float = 120.0

    def as_options(self) -> dict[str, float | int | None]:
        return {
            "slice_elevation_deg": self.elevation_deg,
            "slice_resolution_deg": self.resolution_deg,
            "slice_fov_deg": self.fov_deg,
            "slice_seam_deg": self.seam_deg,
            "slice_lasers": self.lasers,
            "slice_ring_min_range": self.ring_min_range,
            "slice_height_m": self.height,
            "slice_range_max": self.range_max,
        }


def find_rings(points: np.ndarray, config: SliceConfig, source: object = "cloud") -> np.ndarray:
    """The ring (laser) of each point, from the order the points are stored in.

    KITTI stores a sweep laser by laser, top laser first, each laser's returns in azimuth order
    from the seam (``config.seam_deg``) counter-clockwise round to the seam again, and a
    no-return as a missing point. So a ring ends where the azimuth counted from the seam falls
    back by more than :data:`RING_WRAP_DEG`: this needs no elevation, and no bin width. Rings are
    numbered in storage order; a laser without any return has none.

    Args:
        points: ``(N, >=3)`` metres, sensor frame, in stored order.
        config: the seam and the laser count.
        source: named in the error.

    Returns:
        ``(N,)`` int64 ring numbers ``0 .. R-1``, non-decreasing.

    Raises:
        SourceFormatError: more rings than ``config.lasers``: the points are not in that order.
    """
    seam = np.radians((config.seam_deg + 180.0) % 360.0 - 180.0)  # in [-pi, pi)
    azimuth = np.arctan2(points[:, 1], points[:, 0]) - seam  # in (-2 pi, 2 pi)
    azimuth[azimuth < 0] += 2 * np.pi  # [0, 2 pi) from the seam; cheaper than %
    ring = np.r_[0, np.cumsum(np.diff(azimuth) < -np.radians(RING_WRAP_DEG))]
    if ring[-1] >= config.lasers:
        raise SourceFormatError(
            source, f"splits into {ring[-1] + 1} rings for {config.lasers} lasers: the points "
            "are not stored laser by laser, as KITTI stores them",
        )
    return ring


def ring_cones(points: np.ndarray, ring: np.ndarray, config: SliceConfig,
               height: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Each ring's cone ``z = h + rho * tan(e)``, fitted (least squares) to its points farther
    than ``ring_min_range`` (all its points if the cloud has none that far).

    Args:
        points: ``(N, >=3)`` metres, sensor frame.
        ring: ``(N,)`` ring numbers (:func:`find_rings`).
        config: ``ring_min_range``.
        height: every cone's apex, metres, so that ``e`` is the ring's elevation seen from
            ``(0, 0, height)``; ``None`` fits each apex too. A ring whose points' ranges spread
            less than :data:`APEX_MIN_SPREAD` cannot place its apex (a laser that only sees flat
            ground); it takes the apex of the nearest ring, in storage order, that can (the
            neighbouring laser's), or 0 if none can.

    Returns:
        ``h`` ``(R,)`` metres and ``e`` ``(R,)`` degrees; ``e`` is NaN for a ring left without
        points.
    """
    rho = np.hypot(points[:, 0], points[:, 1])
    use = rho > config.ring_min_range
    if not use.any():
        use[:] = True
    r, rho, z = ring[use], rho[use], points[use, 2].astype(np.float64)
    count = np.bincount(r, minlength=ring[-1] + 1).astype(np.float64)

    def total(values: np.ndarray) -> np.ndarray:
        return np.bincount(r, weights=values, minlength=count.size)

    with np.errstate(invalid="ignore", divide="ignore"):
        if height is None:
            rho_mean, z_mean = total(rho) / count, total(z) / count
            d_rho = rho - rho_mean[r]
            var = total(d_rho**2)
            fitted = z_mean - total(d_rho * (z - z_mean[r])) / var * rho_mean
            apex = _from_nearest(fitted, (count > 0) & (var >= count * APEX_MIN_SPREAD**2))
        else:
            apex = np.full(count.size, float(height))
        # the least-squares slope of the line through (0, apex); for a fitted apex the same slope
        tan_e = total(rho * (z - apex[r])) / total(rho**2)
    return apex, np.degrees(np.arctan(tan_e))


def _from_nearest(values: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """``values`` where ``ok``, elsewhere the value at the nearest ``ok`` index (0 if none)."""
    good = np.flatnonzero(ok)
    if good.size == 0:
        return np.zeros_like(values)
    i = np.arange(values.size)
    pos = np.searchsorted(good, i)
    below, above = good[np.maximum(pos - 1, 0)], good[np.minimum(pos, good.size - 1)]
    return values[np.where(np.abs(i - below) <= np.abs(above - i), below, above)]


def nearest_ring(points: np.ndarray, config: SliceConfig, height: float | None = None,
                 source: object = "cloud") -> tuple[np.ndarray, float]:
    """The ring whose elevation (:func:`ring_cones`) is nearest ``config.elevation_deg``.

    Args:
        points: ``(N, >=3)`` metres, sensor frame, in stored order.
        config: the slice settings.
        height: the apex the elevations are seen from; ``None`` fits each ring's own.
        source: named in errors.

    Returns:
        ``(N,)`` bool, the ring's points, and its cone's apex (metres).
    """
    ring = find_rings(points, config, source)
    apex, elevation = ring_cones(points, ring, config, height)
    k = int(np.nanargmin(np.abs(elevation - config.elevation_deg)))
    return ring == k, float(apex[k])


def finite_points(points: np.ndarray, source: object = "cloud") -> np.ndarray:
    """The points with finite coordinates off the vertical axis, in stored order.

    Raises:
        EmptyScanError: there is none.
    """
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    finite = np.isfinite(x) & np.isfinite(y) & np.isfinite(z) & ((x != 0) | (y != 0))
    if not finite.any():
        raise EmptyScanError(source, "no finite points to slice a 2D scan from")
    return points if finite.all() else points[finite]


def estimate_ring_height(points: np.ndarray, config: SliceConfig, source: object = "cloud") -> float:
    """The height the laser nearest the slice plane fires from: its fitted cone's apex, metres.

    ``points`` ``(N, >=3)`` metres in the Velodyne frame, in stored order.
    """
    return nearest_ring(finite_points(points, source), config, None, source)[1]


def slice_mask(points: np.ndarray, config: SliceConfig, height: float | None = None) -> np.ndarray:
    """``(N,)`` bool: the points of the ring nearest ``config.elevation_deg``, seen from
    ``(0, 0, height)`` (``None``: from each ring's own apex). ``points`` ``(N, >=3)`` metres
    in the sensor frame, in stored order."""
    return nearest_ring(points, config, height)[0]


def resample_scan(points: np.ndarray, config: SliceConfig) -> LaserScan:
    """Resample points into a 2D scan in the sensor's x-y plane.

    Beam ``i`` is at ``a_i = -fov/2 + (i + 0.5) * res`` (360 deg: ``-180 + (i + 0.5) * res``) and
    takes the points whose azimuth lies in ``[a_i - res/2, a_i + res/2)``; its range is the
    smallest horizontal distance ``hypot(x, y)`` among them, i.e. the nearest return, as a laser
    in that plane would see it. Beams with no point are no-returns (NaN).

    Args:
        points: ``(N, >=3)`` metres, sensor frame (x forward, y left, z up).
        config: resolution, field of view and range limit.

    Returns:
        The scan, ``round(fov / res)`` beams.
    """
    res = np.radians(config.resolution_deg)
    n = int(round(config.fov_deg / config.resolution_deg))
    angle_min = -np.radians(config.fov_deg) / 2 + res / 2
    azimuth = np.arctan2(points[:, 1], points[:, 0])
    rho = np.hypot(points[:, 0], points[:, 1])
    beam = np.floor((azimuth - (angle_min - res / 2)) / res).astype(np.int64)
    if config.fov_deg >= 360.0:
        beam %= n
    keep = (beam >= 0) & (beam < n) & (rho > 0) & (rho < config.range_max)
    ranges = np.full(n, np.inf)
    np.minimum.at(ranges, beam[keep], rho[keep])
    ranges[~np.isfinite(ranges)] = np.nan
    return LaserScan(ranges.astype(np.float32), angle_min, res, 0.0, config.range_max)


def simulate_scan(points: np.ndarray, config: SliceConfig, *, height: float | None = None,
                  source: object = "cloud") -> LaserScan:
    """A 2D scan from a 3D cloud: the ring nearest the slice plane, resampled (Liao et al.).

    The scan may have no valid beam (every return beyond ``range_max``); callers decide.

    Args:
        points: ``(N, >=3)`` metres in the Velodyne frame, in stored order.
        config: the slice and the scan layout.
        height: the apex the rings' elevations are seen from (metres), see :class:`SliceConfig`.
        source: named in the error when the cloud has no usable point.

    Raises:
        EmptyScanError: no point of the cloud is finite and off the vertical axis.
        SourceFormatError: the points are not stored laser by laser (:func:`find_rings`).
    """
    pts = finite_points(points, source)
    return resample_scan(pts[nearest_ring(pts, config, height, source)[0]], config)
