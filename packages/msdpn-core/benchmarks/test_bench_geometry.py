"""Speed of the per-frame geometry, each beside a baseline measured in the same run.

Targets (issue 2), one core:
- proj-d + ref-d of a 1081-beam scan at 228x304: under 1 ms;
- a 120k-point Velodyne cloud projected and z-buffered into 1242x375: under 10 ms.

And a batch of 16 scans in one ``scan_depth_images_batch`` call against 16 single calls.

Measure with ``pytest packages/msdpn-core/benchmarks --benchmark-enable``; in the test suite
each runs once as a smoke test. Baselines: ``zeros`` (allocating the output images, the floor
any implementation pays) and, for the z-buffer, ``lexsort`` (the previous implementation).
"""

from __future__ import annotations

import numpy as np
import pytest
from msdpn_core.camera import PinholeCamera
from msdpn_core.dropout import random_beam_dropout
from msdpn_core.projection import ProjectedPoints, depth_image, project_points, projected_depth
from msdpn_core.reference import (
    _reference_depth_general,
    _segments,
    reference_depth,
    scan_depth_images,
    scan_depth_images_batch,
)
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform, rotation_from_rpy

LEVEL = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def _indoor_scan() -> LaserScan:
    """A UST-20LX scan of a cluttered room: 1081 beams over 270 degrees, 3 % no-returns."""
    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.normal(0.0, 0.05, 1081))
    ranges = np.clip(4.0 + walk + np.where(rng.random(1081) < 0.02, -2.0, 0.0), 0.3, 19.0)
    ranges[rng.random(1081) < 0.03] = 0.0
    return LaserScan(ranges.astype(np.float32), np.deg2rad(-135.0), np.deg2rad(0.25), 0.02, 20.0)


def _kaist_rig() -> tuple[PinholeCamera, RigidTransform]:
    """A D435i-like camera at the paper's 228x304 input size, level, 12 cm above the laser."""
    camera = PinholeCamera(fx=615.0, fy=615.0, cx=319.5, cy=239.5, width=640, height=480)
    return camera.resize(304, 228), RigidTransform(LEVEL, [0.0, 0.12, 0.03])


def _velodyne_cloud() -> np.ndarray:
    """An HDL-64E-like sweep: 64 rings x 1875 azimuths = 120,000 points, Velodyne frame."""
    rng = np.random.default_rng(1)
    az = np.tile(np.linspace(-np.pi, np.pi, 1875, endpoint=False), 64)
    el = np.repeat(np.deg2rad(np.linspace(-24.9, 2.0, 64)), 1875)
    r = np.clip(rng.gamma(2.0, 8.0, az.size), 1.0, 120.0)
    return np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)], 1)


def _kitti_rig() -> tuple[PinholeCamera, RigidTransform]:
    camera = PinholeCamera(
        fx=721.5377, fy=721.5377, cx=609.5593, cy=172.854, width=1242, height=375
    )
    tilt = rotation_from_rpy(*np.deg2rad([0.4, -0.8, 0.3]))
    return camera, RigidTransform(LEVEL @ tilt, [-0.004, -0.076, -0.272])


def _lexsort_projection(points: np.ndarray, camera: PinholeCamera) -> ProjectedPoints:
    """The previous z-buffer: compact the points in front, then lexsort by (pixel, depth)."""
    z = points[:, 2]
    front = np.flatnonzero(np.isfinite(z) & (z > 1e-6))
    pf, zf = points[front], z[front]
    u = np.rint(camera.fx * pf[:, 0] / zf + camera.cx)
    v = np.rint(camera.fy * pf[:, 1] / zf + camera.cy)
    inside = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    u, v, zf, idx = (
        u[inside].astype(np.int64),
        v[inside].astype(np.int64),
        zf[inside],
        front[inside],
    )
    flat = v * camera.width + u
    order = np.lexsort((zf, flat))
    first = np.ones(order.size, dtype=bool)
    first[1:] = flat[order][1:] != flat[order][:-1]
    keep = order[first]
    return ProjectedPoints(u[keep], v[keep], zf[keep].astype(np.float32), idx[keep])


@pytest.mark.benchmark(group="proj-d + ref-d, 1081 beams, 228x304")
def test_projd_refd(benchmark):
    scan, (camera, laser_to_camera) = _indoor_scan(), _kaist_rig()
    proj, ref = benchmark(
        lambda: (
            projected_depth(scan, camera, laser_to_camera),
            reference_depth(scan, camera, laser_to_camera),
        )
    )
    assert proj.shape == ref.shape == (228, 304)
    assert np.count_nonzero(ref) > ref.size // 2 and np.count_nonzero(proj) > 100


@pytest.mark.benchmark(group="proj-d + ref-d, 1081 beams, 228x304")
def test_scan_depth_images(benchmark):
    """Both images in one call, the scan mapped into the camera once (what the views use)."""
    scan, (camera, laser_to_camera) = _indoor_scan(), _kaist_rig()
    proj, ref = benchmark(lambda: scan_depth_images(scan, camera, laser_to_camera))
    np.testing.assert_array_equal(proj, projected_depth(scan, camera, laser_to_camera))
    np.testing.assert_array_equal(ref, reference_depth(scan, camera, laser_to_camera))


def _dropped_scans(n: int) -> list[LaserScan]:
    """``n`` indoor scans, each with its own half of the beams dropped, as a view's batch."""
    scan = _indoor_scan()
    return [random_beam_dropout(scan, 0.5, (0, k)) for k in range(n)]


@pytest.mark.benchmark(group="proj-d + ref-d of a batch of 16 scans, 228x304")
def test_scan_depth_images_batch(benchmark):
    """One batched call for 16 scans (what a view's ``__getitems__`` makes)."""
    scans, (camera, laser_to_camera) = _dropped_scans(16), _kaist_rig()
    proj, ref = benchmark(lambda: scan_depth_images_batch(scans, camera, laser_to_camera))
    assert proj.shape == ref.shape == (16, 228, 304)


@pytest.mark.benchmark(group="proj-d + ref-d of a batch of 16 scans, 228x304")
def test_scan_depth_images_batch_baseline_one_by_one(benchmark):
    """The baseline: 16 single-scan calls."""
    scans, (camera, laser_to_camera) = _dropped_scans(16), _kaist_rig()
    images = benchmark(lambda: [scan_depth_images(s, camera, laser_to_camera) for s in scans])
    proj, ref = scan_depth_images_batch(scans, camera, laser_to_camera)
    np.testing.assert_array_equal(proj, np.stack([p for p, _ in images]))
    np.testing.assert_array_equal(ref, np.stack([r for _, r in images]))


@pytest.mark.benchmark(group="proj-d + ref-d, 1081 beams, 228x304")
def test_projd_refd_baseline_zeros(benchmark):
    images = benchmark(lambda: (np.zeros((228, 304), np.float32), np.zeros((228, 304), np.float32)))
    assert images[0].shape == (228, 304)


@pytest.mark.benchmark(group="proj-d + ref-d, 1081 beams, 228x304")
def test_projd_refd_general_path(benchmark):
    """The same ref-d through the per-pixel path that a tilted rig takes (pixel order cached)."""
    scan, (camera, laser_to_camera) = _indoor_scan(), _kaist_rig()
    g = laser_to_camera.apply_direction([0.0, 0.0, -1.0])
    ref = benchmark(
        lambda: (
            projected_depth(scan, camera, laser_to_camera),
            _reference_depth_general(camera, g, _segments(scan, laser_to_camera, 0.3)),
        )
    )[1]
    np.testing.assert_allclose(ref, reference_depth(scan, camera, laser_to_camera), rtol=1e-5)


@pytest.mark.benchmark(group="ref-d, tilted rig, 1081 beams, 228x304")
def test_refd_tilted_rig(benchmark):
    scan, (camera, laser_to_camera) = _indoor_scan(), _kaist_rig()
    tilted = RigidTransform(
        laser_to_camera.rotation @ rotation_from_rpy(*np.deg2rad([1.0, 3.0, 0.0])),
        laser_to_camera.translation,
    )
    ref = benchmark(lambda: reference_depth(scan, camera, tilted))
    assert np.count_nonzero(ref) > ref.size // 2


@pytest.mark.benchmark(group="ref-d, camera turned about its axis, 1081 beams, 228x304")
def test_refd_rotated_camera(benchmark):
    """A new rotation about the optical axis on every call, as training augmentation draws."""
    scan, (camera, laser_to_camera) = _indoor_scan(), _kaist_rig()
    turns = iter(np.random.default_rng(5).uniform(-np.pi / 36, np.pi / 36, 100_000))

    def rotated() -> np.ndarray:
        rz = rotation_from_rpy(0.0, 0.0, next(turns))  # about z, the camera's optical axis
        return reference_depth(scan, camera, RigidTransform(rz, [0.0, 0.0, 0.0]) @ laser_to_camera)

    ref = benchmark(rotated)
    assert np.count_nonzero(ref) > ref.size // 2 and not np.all(ref == ref[:1])


@pytest.mark.benchmark(group="Velodyne 120k points -> 1242x375")
def test_velodyne_projection(benchmark):
    cloud, (camera, velo_to_camera) = _velodyne_cloud(), _kitti_rig()
    img = benchmark(
        lambda: depth_image(project_points(velo_to_camera.apply(cloud), camera), camera)
    )
    assert img.shape == (375, 1242) and np.count_nonzero(img) > 10_000


@pytest.mark.benchmark(group="Velodyne 120k points -> 1242x375")
def test_velodyne_projection_baseline_lexsort(benchmark):
    cloud, (camera, velo_to_camera) = _velodyne_cloud(), _kitti_rig()
    img = benchmark(
        lambda: depth_image(_lexsort_projection(velo_to_camera.apply(cloud), camera), camera)
    )
    np.testing.assert_array_equal(
        img, depth_image(project_points(velo_to_camera.apply(cloud), camera), camera)
    )


@pytest.mark.benchmark(group="Velodyne 120k points -> 1242x375")
def test_velodyne_projection_baseline_zeros(benchmark):
    img = benchmark(lambda: np.zeros((375, 1242), np.float32))
    assert img.shape == (375, 1242)
