"""Velodyne point clouds: reading KITTI and NCLT binaries, and simulating a 2D scan from them.

The simulated scan follows Liao et al. (ICRA 2017), which the MSDPN paper uses on KITTI: keep one
horizontal slice of the 3D cloud and resample it like a 2D laser. KITTI's ``.bin`` has no ring
field, so the ring is recovered from the elevation angle (see :func:`find_rings`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from msdpn_core.scan import LaserScan

from msdpn_data.converters.base import EmptyScanError, MissingSourceError, TruncatedFileError

#: Bytes of one KITTI point: float32 x, y, z, reflectance (metres, metres, metres, [0, 1]).
KITTI_POINT_BYTES = 16
#: One NCLT velodyne_sync point: uint16 x, y, z, uint8 intensity, uint8 laser id (little-endian).
NCLT_POINT_DTYPE = np.dtype([("x", "<u2"), ("y", "<u2"), ("z", "<u2"), ("i", "u1"), ("l", "u1")])
#: NCLT's fixed-point scaling: metres = value * 0.005 - 100.
NCLT_SCALE, NCLT_OFFSET = 0.005, -100.0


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
        bin_deg: width of the elevation histogram bins used to find rings.
        ring_min_range: only points farther than this (metres, horizontal) shape the histogram.
        height: height (metres, sensor z) the lasers fire from, so that a ring's points satisfy
            ``z = height + rho * tan(elevation)``; ``None`` estimates it (:func:`estimate_ring_height`).
            Multi-beam lidars fire from points above their origin; seen from the origin, a ring's
            elevation then changes with range and neighbouring rings mix.
        height_search: ``height`` is searched in ``[-height_search, height_search]`` metres.
        range_max: the simulated sensor's largest range, metres.
    """

    elevation_deg: float = 0.0
    resolution_deg: float = 0.25
    fov_deg: float = 360.0
    bin_deg: float = 0.02
    ring_min_range: float = 4.0
    height: float | None = None
    height_search: float = 0.3
    range_max: float = 120.0

    def as_options(self) -> dict[str, float | None]:
        return {
            "slice_elevation_deg": self.elevation_deg,
            "slice_resolution_deg": self.resolution_deg,
            "slice_fov_deg": self.fov_deg,
            "slice_bin_deg": self.bin_deg,
            "slice_ring_min_range": self.ring_min_range,
            "slice_height_m": self.height,
            "slice_height_search_m": self.height_search,
            "slice_range_max": self.range_max,
        }


def elevation_deg(points: np.ndarray, height: float = 0.0) -> np.ndarray:
    """Elevation seen from ``(0, 0, height)``, degrees. ``points`` ``(N, >=3)`` metres."""
    rho = np.hypot(points[:, 0], points[:, 1])
    return np.degrees(np.arctan2(points[:, 2] - height, rho))


def estimate_ring_height(points: np.ndarray, config: SliceConfig, *, max_points: int = 20000) -> float:
    """The height the lasers near the slice plane fire from: the one that makes rings sharpest.

    For each candidate ``h`` in ``[-height_search, height_search]`` (1 cm steps), the elevations
    ``atan2(z - h, rho)`` of the points farther than ``ring_min_range`` and within 6 deg of the
    slice elevation are binned (``bin_deg``); the sharpness is the sum of squared bin counts,
    which is largest when each ring collapses to its own narrow band. Candidates within 1 % of
    the sharpest are ties, resolved to the smallest ``|h|`` (a cloud whose points all lie at one
    range cannot tell heights apart).

    Args:
        points: ``(N, >=3)`` metres, sensor frame.
        config: the slice settings.
        max_points: the points used are thinned to at most this many (every k-th).

    Returns:
        The height, metres.
    """
    rho = np.hypot(points[:, 0], points[:, 1])
    elev0 = np.degrees(np.arctan2(points[:, 2], rho))
    use = (rho > config.ring_min_range) & (np.abs(elev0 - config.elevation_deg) < 6.0)
    pts, rho = points[use], rho[use]
    if pts.shape[0] == 0:
        return 0.0
    step = max(1, pts.shape[0] // max_points)
    z, rho = pts[::step, 2].astype(np.float64), rho[::step]
    heights = np.round(np.arange(-config.height_search, config.height_search + 1e-9, 0.01), 6)
    elev = np.degrees(np.arctan2(z[None, :] - heights[:, None], rho[None, :]))
    nbins = int(np.ceil(16.0 / config.bin_deg))
    idx = np.floor((elev - (config.elevation_deg - 8.0)) / config.bin_deg).astype(np.int64)
    ok = (idx >= 0) & (idx < nbins)
    rows = np.broadcast_to(np.arange(heights.size)[:, None], idx.shape)
    counts = np.bincount((rows * nbins + idx)[ok], minlength=heights.size * nbins)
    sharp = (counts.reshape(heights.size, nbins).astype(np.float64) ** 2).sum(axis=1)
    ties = np.flatnonzero(sharp >= 0.99 * sharp.max())
    return float(heights[ties[np.argmin(np.abs(heights[ties]))]])


def find_rings(elevation: np.ndarray, bin_deg: float) -> np.ndarray:
    """Ring centres from the elevation histogram.

    A spinning multi-beam lidar puts each laser's returns in a narrow elevation band, so the
    histogram of elevations (bins of ``bin_deg``) has one peak per ring, separated by empty or
    nearly empty bins. A ring is a maximal run of bins holding more than 5 % of the median count
    of the non-empty bins; its centre is the count-weighted mean of the run's bin centres.

    Args:
        elevation: ``(N,)`` degrees.
        bin_deg: histogram bin width, degrees.

    Returns:
        ``(R,)`` float64 ring centres, degrees, ascending.
    """
    lo, hi = np.floor(elevation.min() / bin_deg), np.ceil(elevation.max() / bin_deg) + 1
    edges = np.arange(lo, hi + 1) * bin_deg
    counts, _ = np.histogram(elevation, bins=edges)
    occupied = counts > 0.05 * np.median(counts[counts > 0])
    starts = occupied & ~np.r_[False, occupied[:-1]]
    run = (np.cumsum(starts) - 1)[occupied]  # ring number of each occupied bin
    mids = ((edges[:-1] + edges[1:]) / 2)[occupied]
    c = counts[occupied].astype(np.float64)
    return np.bincount(run, weights=c * mids) / np.bincount(run, weights=c)


def slice_bounds(centres: np.ndarray, target_deg: float) -> tuple[float, float]:
    """``[low, high)`` elevation bounds (degrees) of the ring nearest ``target_deg``.

    The band reaches half-way to the neighbouring rings' centres; a ring at either end of the
    fan gets the same half-width on its open side as on its other side.
    """
    b = int(np.argmin(np.abs(centres - target_deg)))
    if centres.size == 1:
        return -np.inf, np.inf
    below = (centres[b] - centres[b - 1]) / 2 if b > 0 else (centres[b + 1] - centres[b]) / 2
    above = (centres[b + 1] - centres[b]) / 2 if b + 1 < centres.size else below
    return centres[b] - below, centres[b] + above


def slice_mask(points: np.ndarray, config: SliceConfig, height: float = 0.0) -> np.ndarray:
    """``(N,)`` bool: the points of the ring nearest ``config.elevation_deg``.

    Elevations are seen from ``(0, 0, height)``. Rings are found (:func:`find_rings`) from the
    points farther than ``ring_min_range``; every point whose elevation is nearer that ring's
    centre than any other ring's belongs to it (:func:`slice_bounds`). ``points`` ``(N, >=3)``
    metres in the sensor frame.
    """
    elev = elevation_deg(points, height)
    far = np.hypot(points[:, 0], points[:, 1]) > config.ring_min_range
    centres = find_rings(elev[far] if far.any() else elev, config.bin_deg)
    low, high = slice_bounds(centres, config.elevation_deg)
    return (elev >= low) & (elev < high)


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


def simulate_scan(points: np.ndarray, config: SliceConfig, *, height: float = 0.0,
                  source: object = "cloud") -> LaserScan:
    """A 2D scan from a 3D cloud: the ring nearest the slice plane, resampled (Liao et al.).

    The scan may have no valid beam (every return beyond ``range_max``); callers decide.

    Args:
        points: ``(N, >=3)`` metres in the Velodyne frame.
        config: the slice and the scan layout.
        height: the lasers' firing height (metres), see :class:`SliceConfig`.
        source: named in the error when the cloud has no usable point.

    Raises:
        EmptyScanError: no point of the cloud is finite and off the vertical axis.
    """
    finite = np.all(np.isfinite(points[:, :3]), axis=1) & (np.hypot(points[:, 0], points[:, 1]) > 0)
    pts = points[finite]
    if pts.shape[0] == 0:
        raise EmptyScanError(source, "no finite points to slice a 2D scan from")
    return resample_scan(pts[slice_mask(pts, config, height)], config)
