import numpy as np
import pytest
from msdpn_core.camera import PinholeCamera
from msdpn_core.projection import depth_image, project_points, project_scan, projected_depth
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

CAM = PinholeCamera(fx=100.0, fy=100.0, cx=50.0, cy=40.0, width=100, height=80)


def _naive(points: np.ndarray, camera: PinholeCamera):
    """Reference z-buffer: lexsort by (pixel, depth, input order), keep the first per pixel."""
    uv, z = camera.project(points)
    ok = np.isfinite(z) & (z > 1e-6) & np.isfinite(uv).all(1)
    idx = np.flatnonzero(ok)
    u, v = np.rint(uv[idx, 0]), np.rint(uv[idx, 1])
    inside = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    idx, u, v = idx[inside], u[inside].astype(int), v[inside].astype(int)
    flat = v * camera.width + u
    order = np.lexsort((idx, z[idx], flat))
    first = np.ones(order.size, bool)
    first[1:] = flat[order][1:] != flat[order][:-1]
    keep = order[first]
    return u[keep], v[keep], z[idx][keep], idx[keep]


def test_hand_computed_projection():
    pts = np.array([[1.0, 0.5, 4.0], [-2.0, 1.0, 5.0]])
    hits = project_points(pts, CAM)
    # (1, 0.5, 4): u = 100 * 0.25 + 50 = 75, v = 100 * 0.125 + 40 = 52.5 -> 52 (half to even)
    # (-2, 1, 5):  u = -40 + 50 = 10, v = 20 + 40 = 60
    assert sorted(
        zip(hits.u.tolist(), hits.v.tolist(), hits.depth.tolist(), hits.index.tolist(), strict=True)
    ) == [(10, 60, 5.0, 1), (75, 52, 4.0, 0)]


def test_pixel_is_nearest_centre():
    pts = np.array([[0.0049, 0.0, 1.0], [0.0051, 0.0, 1.0]])  # u = 50.49 and 50.51
    hits = project_points(pts, CAM)
    assert sorted(hits.u.tolist()) == [50, 51]


def test_behind_outside_and_non_finite_points_are_dropped():
    pts = np.array(
        [
            [0.0, 0.0, -1.0],  # behind
            [0.0, 0.0, 0.0],  # at the centre
            [10.0, 0.0, 1.0],  # right of the image (u = 1050)
            [0.0, -0.405, 1.0],  # v = -0.5 rounds to row 0: inside, on the edge
            [0.0, -0.415, 1.0],  # v = -1.5 rounds to row -2: above the image
            [np.nan, 0.0, 1.0],
            [0.0, 0.0, np.inf],
            [np.inf, 0.0, 1.0],
            [0.0, 0.0, 2.0],
        ]
    )
    hits = project_points(pts, CAM)
    assert sorted(hits.index.tolist()) == [3, 8]


def test_z_buffer_keeps_the_nearest_and_breaks_ties_by_order():
    pts = np.array(
        [
            [0.0, 0.0, 5.0],
            [0.0, 0.0, 3.0],  # same pixel, nearer: wins
            [0.0, 0.0, 4.0],
            [0.2, 0.0, 2.0],  # pixel (60, 40)
            [0.1, 0.0, 1.0],  # pixel (60, 40), nearer: wins
            [0.3, 0.0, 3.0],  # pixel (60, 40) again, farther
            [0.0, 0.1, 1.0],  # pixel (50, 50)
            [0.0, 0.1, 1.0],  # exact duplicate: the first keeps the pixel
        ]
    )
    hits = project_points(pts, CAM)
    got = {
        (int(u), int(v)): (float(d), int(i))
        for u, v, d, i in zip(hits.u, hits.v, hits.depth, hits.index, strict=True)
    }
    assert got == {(50, 40): (3.0, 1), (60, 40): (1.0, 4), (50, 50): (1.0, 6)}
    flat = hits.v * CAM.width + hits.u
    assert np.all(np.diff(flat) > 0)  # ordered by flat pixel index


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_the_naive_z_buffer_on_dense_collisions(seed):
    rng = np.random.default_rng(seed)
    n = 5000
    pts = np.stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.integers(-2, 8, n) * 0.5], 1)
    pts[rng.random(n) < 0.02] = np.nan
    small = PinholeCamera(fx=10.0, fy=10.0, cx=4.5, cy=3.5, width=10, height=8)
    hits = project_points(pts, small)
    u, v, z, idx = _naive(pts, small)
    np.testing.assert_array_equal(hits.u, u)
    np.testing.assert_array_equal(hits.v, v)
    np.testing.assert_array_equal(hits.index, idx)
    np.testing.assert_array_equal(hits.depth, z.astype(np.float32))


def test_skewed_camera_projects_like_camera_project():
    cam = PinholeCamera(fx=100.0, fy=90.0, cx=50.0, cy=40.0, width=100, height=80, skew=7.0)
    pts = np.random.default_rng(3).uniform([-1, -1, 1], [1, 1, 4], (200, 3))
    hits = project_points(pts, cam)
    uv, _ = cam.project(pts[hits.index])
    np.testing.assert_array_equal(hits.u, np.rint(uv[:, 0]))
    np.testing.assert_array_equal(hits.v, np.rint(uv[:, 1]))


def test_empty_input():
    hits = project_points(np.zeros((0, 3)), CAM)
    assert len(hits) == 0
    assert depth_image(hits, CAM).shape == (80, 100)


def test_depth_image_and_projected_depth(level_rig):
    camera, laser_to_camera = level_rig
    # three beams straight ahead and +-10 degrees, 4 m away; one no-return
    angles = np.deg2rad([-10.0, 0.0, 10.0, 20.0])
    scan = LaserScan(
        np.array([4.0, 4.0, 4.0, 0.0], np.float32), angles[0], angles[1] - angles[0], 0.05, 30.0
    )
    hits = project_scan(scan, camera, laser_to_camera)
    np.testing.assert_array_equal(np.sort(hits.index), [0, 1, 2])  # beam numbers
    img = projected_depth(scan, camera, laser_to_camera)
    assert img.dtype == np.float32 and img.shape == camera.size
    assert np.count_nonzero(img) == 3
    # the straight-ahead beam: camera point (0, -0.1, 4) -> u = 31.5 -> 32 (half to even), v = 22.5 -> 22
    assert img[22, 32] == pytest.approx(4.0)
    expected_depth = 4.0 * np.cos(np.deg2rad(10.0))
    np.testing.assert_allclose(
        np.sort(img[img > 0]), [expected_depth, expected_depth, 4.0], rtol=1e-6
    )


def test_project_scan_applies_the_extrinsics():
    laser_to_camera = RigidTransform(np.eye(3), [0.0, 0.0, 2.0])
    scan = LaserScan(
        np.array([0.5], np.float32), np.pi / 2, 0.1, 0.0, 10.0
    )  # laser point (0, 0.5, 0)
    hits = project_scan(scan, CAM, laser_to_camera)  # camera point (0, 0.5, 2): u = 50, v = 65
    assert (int(hits.u[0]), int(hits.v[0]), float(hits.depth[0]), int(hits.index[0])) == (
        50,
        65,
        2.0,
        0,
    )
