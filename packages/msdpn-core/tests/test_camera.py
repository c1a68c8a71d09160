import numpy as np
import pytest
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import GeometryError

CAM = PinholeCamera(fx=500.0, fy=480.0, cx=319.5, cy=239.5, width=640, height=480, skew=1.5)


def _points(n: int = 50, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(-3, 3, n), rng.uniform(-2, 2, n), rng.uniform(1, 20, n)], axis=1)


def test_from_matrix_reads_3x3_and_3x4_and_normalises_scale():
    k = CAM.K
    assert PinholeCamera.from_matrix(k, 640, 480) == CAM
    p = np.hstack([2.0 * k, [[7.0], [8.0], [2.0]]])  # a scaled 3x4 projection
    assert PinholeCamera.from_matrix(p, 640, 480) == CAM


@pytest.mark.parametrize(
    "matrix",
    [
        np.eye(4),
        np.array([[1.0, 0, 0], [0.1, 1, 0], [0, 0, 1]]),
        np.diag([1.0, 1.0, 0.0]),
        np.diag([-1.0, 1.0, 1.0]),
    ],
)
def test_from_matrix_rejects_bad_matrices(matrix):
    with pytest.raises(GeometryError):
        PinholeCamera.from_matrix(matrix, 10, 10)


@pytest.mark.parametrize(
    "kwargs",
    [dict(fx=0.0), dict(fy=-1.0), dict(cx=np.nan), dict(width=0), dict(height=10.5)],
)
def test_invalid_intrinsics_are_rejected(kwargs):
    base = dict(fx=1.0, fy=1.0, cx=0.0, cy=0.0, width=4, height=4)
    with pytest.raises(GeometryError):
        PinholeCamera(**{**base, **kwargs})


def test_project_matches_hand_computation():
    cam = PinholeCamera(fx=100.0, fy=200.0, cx=50.0, cy=40.0, width=100, height=80, skew=10.0)
    uv, z = cam.project(np.array([[1.0, 0.5, 4.0]]))
    # u = 100 * 0.25 + 10 * 0.125 + 50, v = 200 * 0.125 + 40
    np.testing.assert_allclose(uv, [[76.25, 65.0]])
    np.testing.assert_allclose(z, [4.0])


def test_points_behind_the_camera_get_nan_coordinates():
    uv, z = CAM.project(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 2.0]]))
    assert np.isnan(uv[:2]).all() and np.isfinite(uv[2]).all()
    np.testing.assert_array_equal(z, [-1.0, 0.0, 2.0])


def test_project_unproject_round_trip():
    p = _points()
    uv, z = CAM.project(p)
    np.testing.assert_allclose(CAM.unproject(uv, z), p, rtol=1e-12, atol=1e-12)


def test_pixel_rays_are_unit_depth_unprojections():
    cam = PinholeCamera(fx=10.0, fy=12.0, cx=2.5, cy=1.5, width=6, height=4, skew=0.3)
    rays = cam.pixel_rays()
    v, u = np.mgrid[0:4, 0:6]
    expected = cam.unproject(np.stack([u.ravel(), v.ravel()], 1), np.ones(24)).reshape(4, 6, 3)
    np.testing.assert_allclose(rays, expected)
    uv, _ = cam.project(rays.reshape(-1, 3))
    np.testing.assert_allclose(uv, np.stack([u.ravel(), v.ravel()], 1), atol=1e-12)


@pytest.mark.parametrize("size", [(320, 240), (304, 228), (1000, 123), (641, 481)])
def test_resize_then_project_equals_project_then_rescale(size):
    """Pixel centres map as u' = (u + 0.5) * s - 0.5 under a resize (the cv2.resize grid)."""
    w, h = size
    small = CAM.resize(w, h)
    p = _points()
    uv, _ = CAM.project(p)
    sx, sy = w / CAM.width, h / CAM.height
    rescaled = np.stack([(uv[:, 0] + 0.5) * sx - 0.5, (uv[:, 1] + 0.5) * sy - 0.5], 1)
    uv_small, _ = small.project(p)
    np.testing.assert_allclose(uv_small, rescaled, rtol=1e-12, atol=1e-9)
    assert (small.width, small.height) == size


def test_scale_rounds_size_and_uses_exact_ratios():
    half = CAM.scale(0.5)
    assert (half.width, half.height) == (320, 240)
    assert half.fx == CAM.fx * 0.5 and half.cx == (CAM.cx + 0.5) * 0.5 - 0.5
    odd = PinholeCamera(fx=100.0, fy=100.0, cx=50.0, cy=50.0, width=101, height=101).scale(0.5)
    assert (odd.width, odd.height) == (50, 50)
    assert odd.fx == pytest.approx(100.0 * 50 / 101)


def test_resize_round_trip_restores_intrinsics():
    back = CAM.resize(228, 304).resize(CAM.width, CAM.height)
    np.testing.assert_allclose(back.K, CAM.K, rtol=1e-12)


def test_crop_shifts_the_principal_point():
    crop = CAM.crop(left=100, top=50, width=200, height=100)
    p = _points()
    uv, _ = CAM.project(p)
    uv_crop, _ = crop.project(p)
    np.testing.assert_allclose(uv_crop, uv - [100, 50], atol=1e-9)
    assert crop.size == (100, 200)


def test_crop_outside_the_image_is_rejected():
    with pytest.raises(GeometryError):
        CAM.crop(left=600, top=0, width=100, height=10)
    with pytest.raises(GeometryError):
        CAM.crop(left=-1, top=0, width=10, height=10)


def test_flip_mirrors_columns_and_negates_x():
    flipped = CAM.flip_horizontal()
    p = _points()
    uv, _ = CAM.project(p)
    uv_f, _ = flipped.project(p * [-1, 1, 1])
    np.testing.assert_allclose(uv_f[:, 0], CAM.width - 1 - uv[:, 0], atol=1e-9)
    np.testing.assert_allclose(uv_f[:, 1], uv[:, 1], atol=1e-9)
    assert flipped.flip_horizontal() == CAM


def test_size_is_height_width():
    assert CAM.size == (480, 640)
