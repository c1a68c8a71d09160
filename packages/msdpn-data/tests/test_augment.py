"""Augmentation geometry: mirror, zoom and rotation as camera changes, resampling, colour jitter."""

from __future__ import annotations

import numpy as np
import pytest
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform, rotation_from_rpy
from msdpn_data.augment import (
    Augmentation,
    AugmentConfig,
    AugmentError,
    SampleGeometry,
    augmented_geometry,
    draw_augmentation,
    jitter_colour,
    mirror_extrinsics,
    optical_axis_rotation,
    zoom,
)
from msdpn_data.resample import (
    area_reduce,
    invert_affine,
    pixel_map,
    reduction,
    warp_linear,
    warp_nearest,
)

CAM = PinholeCamera(fx=210.0, fy=190.0, cx=150.3, cy=110.8, skew=1.5, width=304, height=228)
T = RigidTransform(rotation_from_rpy(-1.52, 0.03, -1.58), [0.02, 0.08, -0.05])


def project(k: PinholeCamera, t: RigidTransform, p_laser: np.ndarray) -> np.ndarray:
    """Independent pinhole projection: (N, 3) laser points -> (N, 2) continuous pixels."""
    p = p_laser @ t.rotation.T + t.translation
    x, y = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
    return np.stack([k.fx * x + k.skew * y + k.cx, k.fy * y + k.cy], axis=1)


def laser_points(n: int = 200, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.6, 0.6, n)
    r = rng.uniform(1.0, 8.0, n)
    return np.stack([r * np.cos(a), r * np.sin(a), rng.uniform(-0.2, 0.2, n)], axis=1)


def test_mirror_conjugation_mirrors_the_projection() -> None:
    """R' = F_c R F_l, t' = F_c t, flipped K and the laser mirrored (y -> -y) give u' = W-1-u."""
    p = laser_points()
    t2 = mirror_extrinsics(T)
    assert np.linalg.det(t2.rotation) == pytest.approx(1.0)
    uv = project(CAM, T, p)
    uv2 = project(CAM.flip_horizontal(), t2, p * [1.0, -1.0, 1.0])
    np.testing.assert_allclose(uv2[:, 0], CAM.width - 1 - uv[:, 0], atol=1e-9)
    np.testing.assert_allclose(uv2[:, 1], uv[:, 1], atol=1e-9)


def test_laser_scan_mirrored_is_the_laser_mirror() -> None:
    scan = LaserScan(np.linspace(1.0, 3.0, 11), angle_min=-0.4, angle_increment=0.1)
    mirrored = scan.mirrored().points()
    np.testing.assert_allclose(mirrored[::-1], scan.points() * [1.0, -1.0, 1.0], atol=1e-12)


def test_zoom_magnifies_about_the_image_centre() -> None:
    z = zoom(CAM, 1.3)
    uv = project(CAM, T, laser_points())
    uv_z = project(z, T, laser_points())
    centre = np.array([(CAM.width - 1) / 2, (CAM.height - 1) / 2])
    np.testing.assert_allclose(uv_z, 1.3 * (uv - centre) + centre, atol=1e-9)
    assert z.size == CAM.size


def test_rotation_about_the_optical_axis_is_the_affine_pixel_map() -> None:
    rz = optical_axis_rotation(np.deg2rad(4.0))
    t_rot = RigidTransform(rz, np.zeros(3)) @ T
    p = laser_points()
    a = pixel_map(CAM, CAM, rz)
    uv = project(CAM, T, p)
    np.testing.assert_allclose(project(CAM, t_rot, p), uv @ a[:, :2].T + a[:, 2], atol=1e-9)


def test_augmented_geometry_composes_zoom_rotation_and_mirror() -> None:
    base = SampleGeometry(camera=CAM, laser_to_camera=T, gravity=np.array([0.1, 0.2, -0.97]))
    aug = Augmentation(scale=1.2, angle=np.deg2rad(-3.0), flip=True)
    geo = augmented_geometry(base, aug)
    assert geo.mirrored
    np.testing.assert_allclose(geo.gravity, [0.1, -0.2, -0.97])
    p = laser_points()
    uv_base = project(CAM, T, p)
    a = pixel_map(CAM, geo.camera, geo.camera_map)
    uv_aug = project(geo.camera, geo.laser_to_camera, p * [1.0, -1.0, 1.0])
    np.testing.assert_allclose(uv_aug, uv_base @ a[:, :2].T + a[:, 2], atol=1e-9)
    assert augmented_geometry(base, Augmentation(scale=2.0), divide_depth=True).depth_factor == 0.5


@pytest.mark.parametrize("size", [(160, 280), (150, 200), (100, 130)])
def test_area_reduction_then_warp_matches_the_intrinsics(size: tuple[int, int]) -> None:
    """A smooth blob lands where the cropped and resized camera puts it."""
    src = PinholeCamera(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)
    vs, us = np.mgrid[0:480, 0:640]
    blob = 255 * np.exp(-((us - 303.5) ** 2 + (vs - 203.5) ** 2) / (2 * 8.0**2))
    img = np.repeat(np.rint(blob).astype(np.uint8)[..., None], 3, axis=2)
    box = (80, 40, 320, 560)
    dst = src.crop(left=40, top=80, width=560, height=320).resize(size[1], size[0])
    region, reduced = reduction(box, size)
    top, left, h, w = region
    assert h % reduced[0] == 0 and w % reduced[1] == 0 and h <= 320 and w <= 560
    reduced_cam = src.crop(left, top, w, h).resize(reduced[1], reduced[0])
    small = area_reduce(img, region, reduced)
    out = warp_linear(small, invert_affine(pixel_map(reduced_cam, dst)), size)
    gray = out[..., 0].astype(np.float64)
    vv, uu = np.mgrid[0 : size[0], 0 : size[1]]
    centroid = np.array([(uu * gray).sum(), (vv * gray).sum()]) / gray.sum()
    expected = pixel_map(src, dst) @ [303.5, 203.5, 1.0]
    np.testing.assert_allclose(centroid, expected, atol=0.05)  # a half source pixel is >= 0.1


def test_warp_nearest_copies_source_values_at_rounded_coordinates() -> None:
    rng = np.random.default_rng(3)
    depth = rng.uniform(1, 10, (120, 160)).astype(np.float32)
    src = PinholeCamera(fx=100.0, fy=100.0, cx=79.5, cy=59.5, width=160, height=120)
    dst = src.resize(64, 48)  # factor 2.5: source coordinates are never half-way
    geo = augmented_geometry(
        SampleGeometry(camera=dst, laser_to_camera=T, gravity=np.array([0.0, 0, -1])),
        Augmentation(angle=np.deg2rad(7.0), flip=True),
    )
    back = invert_affine(pixel_map(src, geo.camera, geo.camera_map))
    out = warp_nearest(depth, back, (48, 64))
    vv, uu = np.mgrid[0:48, 0:64]
    su = back[0, 0] * uu + back[0, 1] * vv + back[0, 2]
    sv = back[1, 0] * uu + back[1, 1] * vv + back[1, 2]
    iu, iv = np.floor(su + 0.5).astype(int), np.floor(sv + 0.5).astype(int)
    inside = (iu >= 0) & (iu < 160) & (iv >= 0) & (iv < 120)
    no_tie = (np.abs(su - np.floor(su) - 0.5) > 1e-3) & (np.abs(sv - np.floor(sv) - 0.5) > 1e-3)
    ok = inside & no_tie
    assert ok.mean() > 0.8
    np.testing.assert_array_equal(out[ok], depth[iv[ok], iu[ok]])
    assert set(np.unique(out)) <= set(np.unique(depth)) | {0.0}  # never an interpolated value


def test_draw_is_deterministic_and_in_range() -> None:
    cfg = AugmentConfig(scale=(1.0, 1.5), rotation_deg=5.0, brightness=0.4)
    draws = [draw_augmentation(cfg, np.random.default_rng([7, 0, i])) for i in range(200)]
    again = [draw_augmentation(cfg, np.random.default_rng([7, 0, i])) for i in range(200)]
    assert draws == again
    assert all(1.0 <= d.scale <= 1.5 and abs(d.angle) <= np.deg2rad(5.0) for d in draws)
    assert all(0.6 <= d.brightness <= 1.4 for d in draws)
    flips = np.mean([d.flip for d in draws])
    assert 0.35 < flips < 0.65


def test_colour_jitter() -> None:
    rng = np.random.default_rng(0)
    rgb = rng.uniform(0.2, 0.6, (8, 10, 3)).astype(np.float32)
    np.testing.assert_allclose(jitter_colour(rgb.copy(), Augmentation(brightness=1.5)), rgb * 1.5, rtol=1e-6)
    gray = jitter_colour(rgb.copy(), Augmentation(saturation=0.0))
    np.testing.assert_allclose(gray[..., 0], gray[..., 2], atol=1e-6)
    np.testing.assert_allclose(gray[..., 0], rgb @ np.float32([0.299, 0.587, 0.114]), atol=1e-6)
    flat = jitter_colour(rgb.copy(), Augmentation(contrast=0.0))
    assert np.ptp(flat) < 1e-6
    assert jitter_colour(rgb.copy(), Augmentation(brightness=3.0)).max() == 1.0


@pytest.mark.parametrize(
    "kwargs", [{"scale": (1.5, 1.0)}, {"rotation_deg": -1.0}, {"flip_probability": 2.0}, {"contrast": -0.1}]
)
def test_bad_config(kwargs: dict) -> None:
    with pytest.raises(AugmentError):
        AugmentConfig(**kwargs)


def test_opencv_nearest_rounds_pixel_centres() -> None:
    """The pixel-centre convention our maps assume: an integer shift moves values exactly."""
    img = np.arange(30, dtype=np.float32).reshape(5, 6)
    shifted = warp_nearest(img, np.array([[1.0, 0, 2], [0, 1.0, 1]]), (3, 4))
    np.testing.assert_array_equal(shifted, img[1:4, 2:6])
