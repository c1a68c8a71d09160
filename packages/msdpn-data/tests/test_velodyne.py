"""The 2D slice of a Velodyne sweep on real-like fixtures and on real KITTI HDL-64E sweeps.

Targets (issue 15) on every real frame available: at least half of the 1,440 beams of the
0.25-deg, 360-deg scan valid, and a median distance under 10 cm from a valid beam's point to the
nearest real point of the ring it was cut from. The committed real frame (tests/data/) always
runs; the five shared frames run where the shared data is found.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from msdpn_data.converters.velodyne import (
    SliceConfig,
    estimate_ring_height,
    find_rings,
    read_kitti_velodyne,
    resample_scan,
    ring_cones,
    simulate_scan,
    slice_mask,
)
from msdpn_data.files import SourceFormatError
from msdpn_test_helpers import sweeps

COMMITTED, SAMPLE = sweeps.real_samples(__file__)
needs_sample = pytest.mark.skipif(
    SAMPLE is None or not SAMPLE.is_dir(),
    reason="shared real KITTI sample not found: set MSDPN_SHARED_DATA or put it at "
           "<repository root>/../shared/data",
)
SAMPLE_FRAMES = [f"{i:010d}" for i in range(5)]
LASERS = sweeps.hdl64_lasers()


@functools.cache
def fixture_sweep(frame: int) -> sweeps.Sweep:
    return sweeps.hdl64_sweep(frame)


def committed_sweep() -> np.ndarray:
    return sweeps.read_velodyne_gz(COMMITTED / "0000000000.bin.gz")


def sample_sweep(name: str) -> np.ndarray:
    return read_kitti_velodyne(SAMPLE / "frames" / "velodyne_points" / "data" / f"{name}.bin")


def reference_rings(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The real sweep's rings as this test sees them, independently of the library: a new ring
    wherever the azimuth in [0, 360) falls by more than half a turn; each ring's elevation from
    ``np.polyfit`` of z on the horizontal range of its points beyond 4 m.

    Returns ``(N,)`` ring numbers and ``(R,)`` elevations, degrees.
    """
    azimuth = np.degrees(np.arctan2(points[:, 1], points[:, 0])) % 360.0
    ring = np.r_[0, np.cumsum(np.diff(azimuth) < -180.0)]
    rho = np.hypot(points[:, 0], points[:, 1])
    far = rho > 4.0
    slopes = [np.polyfit(rho[far & (ring == k)], points[far & (ring == k), 2], 1)[0]
              for k in range(ring[-1] + 1)]
    return ring, np.degrees(np.arctan(slopes))


def beam_gaps(scan_ranges: np.ndarray, scan_angles: np.ndarray, ring_points: np.ndarray) -> np.ndarray:
    """Horizontal distance (metres) from each valid beam's point to the nearest ring point."""
    ok = np.isfinite(scan_ranges)
    r, a = scan_ranges[ok], scan_angles[ok]
    beams = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    d = beams[:, None, :] - ring_points[None, :, :2].astype(np.float64)
    return np.sqrt((d**2).sum(axis=2).min(axis=1))


def check_targets(points: np.ndarray, ring: np.ndarray, k: int) -> None:
    """The default scan meets the issue's targets against ring ``k``, and is cut from it alone."""
    scan = simulate_scan(points, SliceConfig())
    assert len(scan) == 1440
    valid = np.isfinite(scan.ranges)
    assert valid.mean() >= 0.5, f"{valid.sum()} of 1440 beams valid"
    gaps = beam_gaps(scan.ranges, scan.angles, points[ring == k])
    assert np.median(gaps) < 0.10, f"median {np.median(gaps):.3f} m from the ring"
    want = resample_scan(points[ring == k], SliceConfig()).ranges
    np.testing.assert_array_equal(scan.ranges, want)


# --- the fixtures behave like real sweeps -------------------------------------------------------
def test_fixture_has_the_real_sweeps_properties() -> None:
    sweep = fixture_sweep(0)
    pts, laser = sweep.points.astype(np.float64), sweep.laser
    assert sweep.points.dtype == np.float32
    assert np.all(np.diff(laser) >= 0) and np.unique(laser).size == 64  # laser by laser, top first
    spacing = -np.diff(LASERS.elevation_deg)
    assert spacing.min() >= 0.33 and spacing.max() <= 0.5 and np.ptp(spacing) > 0.1  # uneven
    azimuth = np.degrees(np.arctan2(pts[:, 1], pts[:, 0])) % 360.0
    same = np.diff(laser) == 0
    assert np.diff(azimuth)[same].min() > -0.1  # each laser counter-clockwise from 0 deg
    assert np.all(np.isfinite(pts)) and np.linalg.norm(pts[:, :3], axis=1).min() >= 2.5
    assert 0.8 * 64 * 2000 < len(pts) < 0.99 * 64 * 2000  # no-returns are missing points
    # seen from the origin, a ring's elevation changes with range (firing points above the origin)
    rho = np.hypot(pts[:, 0], pts[:, 1])
    k = int(np.argmin(np.abs(LASERS.elevation_deg)))
    seen = np.degrees(np.arctan2(pts[:, 2], rho))[laser == k]
    assert np.ptp(np.percentile(seen, [5, 95])) > 0.4
    # blur: 90 % of a ring within about 0.1 deg of its cone seen from its firing point
    seen = np.degrees(np.arctan2(pts[laser == k, 2] - LASERS.height[k], rho[laser == k] - LASERS.ahead[k]))
    assert 0.08 < np.ptp(np.percentile(seen, [5, 95])) < 0.12


# --- rings from the storage order ---------------------------------------------------------------
def test_rings_are_the_lasers_in_storage_order() -> None:
    sweep = fixture_sweep(0)
    config = SliceConfig()
    np.testing.assert_array_equal(find_rings(sweep.points, config), sweep.laser)
    # a laser without any return has no ring; the others keep theirs, in order
    keep = (sweep.laser != 5) & ~((sweep.laser == 6) & (np.arange(len(sweep.laser)) % 50 != 0))
    _, want = np.unique(sweep.laser[keep], return_inverse=True)
    np.testing.assert_array_equal(find_rings(sweep.points[keep], config), want)


def test_cones_are_the_lasers() -> None:
    sweep = fixture_sweep(0)
    config = SliceConfig()
    apex, elevation = ring_cones(sweep.points, find_rings(sweep.points, config), config)
    np.testing.assert_allclose(elevation, LASERS.elevation_deg, atol=0.06)
    want_apex = LASERS.height - LASERS.ahead * np.tan(np.radians(LASERS.elevation_deg))
    np.testing.assert_allclose(apex[:40], want_apex[:40], atol=0.005)  # those that see walls
    np.testing.assert_allclose(apex, want_apex, atol=0.02)  # the rest take a neighbour's
    # seen from one given height instead, elevations shift by (apex - height) / range
    _, seen = ring_cones(sweep.points, find_rings(sweep.points, config), config, height=0.0)
    assert np.all(seen[:32] > elevation[:32] + 0.1)


def test_out_of_order_cloud_is_refused() -> None:
    cloud = np.random.default_rng(0).permutation(fixture_sweep(0).points)
    with pytest.raises(SourceFormatError, match=r"^x\.bin: splits into \d+ rings for 64 lasers: "
                       r"the points are not stored laser by laser"):
        simulate_scan(cloud, SliceConfig(), source="x.bin")


@pytest.mark.parametrize("frame", [0, 8])
def test_fixture_slice_is_the_laser_nearest_each_plane(frame: int) -> None:
    """Every laser's elevation as the slice plane gives exactly that laser's points. (Frame 8
    is where the elevation histogram put a 57-point sliver nearest 0 deg.)"""
    sweep = fixture_sweep(frame)
    wrong = [k for k, e in enumerate(LASERS.elevation_deg)
             if not np.array_equal(slice_mask(sweep.points, SliceConfig(elevation_deg=e)), sweep.laser == k)]
    assert wrong == []


@pytest.mark.parametrize("frame", range(0, 10, 2))
def test_fixture_scan_meets_the_targets(frame: int) -> None:
    sweep = fixture_sweep(frame)
    check_targets(sweep.points, sweep.laser, int(np.argmin(np.abs(LASERS.elevation_deg))))
    k = int(np.argmin(np.abs(LASERS.elevation_deg)))
    assert estimate_ring_height(sweep.points, SliceConfig()) == pytest.approx(
        LASERS.height[k] - LASERS.ahead[k] * np.tan(np.radians(LASERS.elevation_deg[k])), abs=0.003)


# --- real sweeps --------------------------------------------------------------------------------
def check_real_sweep(points: np.ndarray) -> None:
    """The premise (stored laser by laser), the targets, and every laser as the slice plane."""
    ring, elevation = reference_rings(points)
    assert ring[-1] + 1 == 64 and np.all(np.diff(elevation) < 0)  # 64 lasers, top first
    np.testing.assert_array_equal(find_rings(points, SliceConfig()), ring)
    check_targets(points, ring, int(np.argmin(np.abs(elevation))))
    wrong = [k for k, e in enumerate(elevation)
             if not np.array_equal(slice_mask(points, SliceConfig(elevation_deg=e)), ring == k)]
    assert wrong == []


def test_committed_real_sweep() -> None:
    points = committed_sweep()
    assert points.shape == (114_278, 4) and np.all(np.isfinite(points))
    # each stored ring is one laser's cone: its points lie within hundredths of a degree of it
    ring, _ = reference_rings(points)
    rho = np.hypot(points[:, 0], points[:, 1]).astype(np.float64)
    apex, elevation = ring_cones(points, ring, SliceConfig())
    off = np.degrees(np.arctan2(points[:, 2] - apex[ring], rho)) - elevation[ring]
    assert np.percentile(np.abs(off[rho > 4]), 99) < 0.01
    check_real_sweep(points)
    assert estimate_ring_height(points, SliceConfig()) == pytest.approx(0.2065, abs=0.001)


@needs_sample
@pytest.mark.parametrize("name", SAMPLE_FRAMES)
def test_shared_real_sweeps(name: str) -> None:
    check_real_sweep(sample_sweep(name))
