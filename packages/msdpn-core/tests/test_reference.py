import numpy as np
import pytest
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import GeometryError
from msdpn_core.projection import projected_depth, projected_depth_batch
from msdpn_core.reference import (
    _reference_depth_general,
    _reference_depth_strips,
    _segments,
    reference_depth,
    scan_depth_images,
    scan_depth_images_batch,
)
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform, rotation_from_rpy


def _scan(angles_deg: np.ndarray, ranges: np.ndarray, **kw) -> LaserScan:
    a = np.deg2rad(angles_deg)
    return LaserScan(
        np.asarray(ranges, np.float32),
        a[0],
        a[1] - a[0],
        kw.get("range_min", 0.02),
        kw.get("range_max", 60.0),
    )


def _brute_force(scan, camera, laser_to_camera, gravity, max_gap):
    """Every pixel against every strip, solving ray = a + s e + lambda g directly."""
    r = scan.ranges.astype(np.float64)
    pts = laser_to_camera.apply(scan.points(keep_invalid=True))
    g = laser_to_camera.apply_direction(np.asarray(gravity, float) / np.linalg.norm(gravity))
    join = scan.valid[:-1] & scan.valid[1:] & (np.abs(np.diff(r)) < max_gap)
    a, b = pts[:-1][join], pts[1:][join]
    d = camera.pixel_rays().reshape(-1, 1, 3)
    e = b - a
    # Cramer's rule on [d, -e, -g] [mu, s, lambda]^T = a, each determinant as a triple product
    eg = np.cross(e, g)
    det = (d * eg).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = (a * eg).sum(-1) / det
        s = -(d * np.cross(a, g)).sum(-1) / det
    hit = (np.abs(det) > 1e-12) & (s >= -1e-9) & (s <= 1 + 1e-9) & (mu > 0)
    depth = np.where(hit, mu, np.inf).min(axis=1)
    depth[~np.isfinite(depth)] = 0.0
    return depth.reshape(camera.size).astype(np.float32)


def test_wall_parallel_to_the_image_plane_gives_a_constant_band(level_rig):
    camera, laser_to_camera = level_rig
    angles = np.linspace(-20.0, 20.0, 161)
    scan = _scan(angles, 5.0 / np.cos(np.deg2rad(angles)))  # the wall x = 5 m
    ref = reference_depth(scan, camera, laser_to_camera)
    assert ref.dtype == np.float32 and ref.shape == camera.size
    # a column is covered when its ray's azimuth lies within the scan's +-20 degrees
    xn = (np.arange(camera.width) - camera.cx) / camera.fx
    covered = np.abs(np.rad2deg(np.arctan(xn))) <= 20.0
    assert covered.any() and not covered.all()
    np.testing.assert_allclose(ref[:, covered], 5.0, rtol=1e-6)  # every row: extruded along gravity
    assert np.all(ref[:, ~covered] == 0)


def test_slanted_wall_depth_follows_the_geometry(level_rig):
    camera, laser_to_camera = level_rig
    angles = np.linspace(-60.0, 60.0, 481)
    a = np.deg2rad(angles)
    # the wall x = 5 + 0.5 y (laser frame); the camera sits 0.1 m below the laser, so the
    # wall in camera coordinates is z = 5 - 0.5 x, and the column with ray x/z = xn sees
    # depth z = 5 / (1 + 0.5 xn).
    scan = _scan(angles, 5.0 / (np.cos(a) - 0.5 * np.sin(a)))
    ref = reference_depth(scan, camera, laser_to_camera, max_gap=1.0)
    xn = (np.arange(camera.width) - camera.cx) / camera.fx
    expected = 5.0 / (1.0 + 0.5 * xn)
    np.testing.assert_allclose(ref, np.broadcast_to(expected, camera.size), rtol=1e-5)


def test_a_gap_larger_than_max_gap_leaves_a_hole(level_rig):
    camera, laser_to_camera = level_rig
    angles = np.arange(-30.0, 30.1, 3.0)  # coarse beams: whole columns fall between two beams
    ranges = np.where(angles < 0, 6.0, 4.0)  # a step of 2 m at the optical axis
    scan = _scan(angles, ranges)
    holed = reference_depth(scan, camera, laser_to_camera, max_gap=0.3)
    joined = reference_depth(scan, camera, laser_to_camera, max_gap=3.0)
    laser_az = np.rad2deg(np.arctan2(-(np.arange(camera.width) - camera.cx) / camera.fx, 1.0))
    between = (laser_az > -3.0) & (laser_az < 0.0)  # columns whose rays pass between the beams
    assert between.any()
    assert np.all(holed[:, between] == 0) and np.all(joined[:, between] > 0)
    assert np.all(holed[:, ~between & (np.abs(laser_az) < 29.0)] > 0)
    # away from the step, the two agree
    np.testing.assert_array_equal(holed[:, ~between], joined[:, ~between])


def test_an_invalid_beam_breaks_the_polyline(level_rig):
    camera, laser_to_camera = level_rig
    angles = np.arange(-30.0, 30.1, 3.0)
    ranges = np.full(angles.size, 4.0)
    scan = _scan(angles, ranges)
    broken = scan.masked(angles != 0.0)  # the straight-ahead beam returns nothing
    ref, ref_broken = (reference_depth(s, camera, laser_to_camera) for s in (scan, broken))
    laser_az = np.rad2deg(np.arctan2(-(np.arange(camera.width) - camera.cx) / camera.fx, 1.0))
    gap = np.abs(laser_az) < 3.0
    assert np.all(ref[:, gap] > 0) and np.all(ref_broken[:, gap] == 0)


def test_level_rig_fills_whole_columns_with_the_segment_depth(level_rig):
    camera, laser_to_camera = level_rig
    rng = np.random.default_rng(0)
    angles = np.linspace(-45.0, 45.0, 361)
    ranges = np.clip(3.0 + np.cumsum(rng.normal(0, 0.05, angles.size)), 0.5, None)
    ranges[rng.random(angles.size) < 0.05] = 0.0
    ref = reference_depth(_scan(angles, ranges), camera, laser_to_camera)
    assert np.all(ref == ref[:1])  # every row identical: each column holds one depth
    assert np.count_nonzero(ref[0]) > camera.width // 2


def test_agrees_with_brute_force_on_a_level_rig(level_rig):
    camera, laser_to_camera = level_rig
    rng = np.random.default_rng(1)
    angles = np.linspace(-50.0, 50.0, 201)
    ranges = np.clip(4.0 + np.cumsum(rng.normal(0, 0.15, angles.size)), 0.5, None)
    scan = _scan(angles, ranges)
    got = reference_depth(scan, camera, laser_to_camera)
    np.testing.assert_allclose(
        got, _brute_force(scan, camera, laser_to_camera, (0, 0, -1), 0.3), rtol=1e-5
    )


def test_fast_path_and_general_path_agree(level_rig):
    camera, laser_to_camera = level_rig
    rng = np.random.default_rng(2)
    angles = np.linspace(-135.0, 135.0, 1081)  # wider than the image, and partly behind it
    ranges = np.clip(5.0 + np.cumsum(rng.normal(0, 0.1, angles.size)), 0.3, None)
    ranges[rng.random(angles.size) < 0.03] = np.nan
    scan = _scan(angles, ranges)
    fast = reference_depth(scan, camera, laser_to_camera)
    general = _reference_depth_general(
        camera,
        laser_to_camera.apply_direction([0.0, 0.0, -1.0]),
        _segments(scan, laser_to_camera, 0.3),
    )
    np.testing.assert_allclose(general, fast, rtol=1e-6)
    assert np.count_nonzero(fast) > fast.size // 2


@pytest.mark.parametrize(
    "rpy_deg, gravity, skew",
    [
        ((0.0, 10.0, 0.0), (0, 0, -1), 0.0),  # camera pitched down 10 degrees
        ((5.0, -3.0, 8.0), (0, 0, -1), 0.0),  # a generally mis-aligned camera
        ((0.0, 0.0, 0.0), (0.2, -0.1, -1), 0.0),  # a tilted laser: gravity given explicitly
        ((0.0, 0.0, 0.0), (0, 0, -1), 4.0),  # skewed pixels
        ((0.0, 90.0, 0.0), (0, 0, -1), 0.0),  # looking straight down: angles span the full circle
        ((0.0, 75.0, 20.0), (0, 0, -1), 0.0),  # steeply down, the vanishing point inside the image
    ],
)
def test_tilted_gravity_agrees_with_brute_force(level_rig, rpy_deg, gravity, skew):
    level = level_rig[1].rotation
    camera = PinholeCamera(fx=40.0, fy=42.0, cx=31.5, cy=23.5, width=64, height=48, skew=skew)
    tilt = rotation_from_rpy(*np.deg2rad(rpy_deg))  # in the laser frame
    laser_to_camera = RigidTransform(level @ tilt.T, [0.05, -0.1, 0.02])
    rng = np.random.default_rng(3)
    angles = np.linspace(-60.0, 60.0, 241)
    ranges = np.clip(4.0 + np.cumsum(rng.normal(0, 0.1, angles.size)), 0.5, None)
    scan = _scan(angles, ranges)
    got = reference_depth(scan, camera, laser_to_camera, gravity=gravity)
    expected = _brute_force(scan, camera, laser_to_camera, gravity, 0.3)
    np.testing.assert_allclose(got, expected, rtol=1e-5)
    assert np.count_nonzero(got) > got.size // 5
    assert not np.all(got == got[:1])  # no longer constant down the columns


@pytest.mark.parametrize(
    "angle_deg, mirrored, skew",
    [(5.0, False, 0.0), (-3.0, True, 0.0), (30.0, False, 2.5), (170.0, False, 0.0), (-50.0, True, -1.5)],
)
def test_rig_turned_about_the_optical_axis_agrees_with_brute_force(level_rig, angle_deg, mirrored, skew):
    """Gravity parallel to the image plane (what rotation and flip augmentation produce) takes
    the per-row span path; it must match every-pixel-against-every-strip and the sorted path."""
    camera = PinholeCamera(fx=40.0, fy=42.0, cx=31.5, cy=23.5, width=64, height=48, skew=skew)
    c, s = np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ level_rig[1].rotation
    if mirrored:  # camera x -> -x and laser y -> -y, as the flip augmentation pairs them
        rotation = np.diag([-1.0, 1.0, 1.0]) @ rotation @ np.diag([1.0, -1.0, 1.0])
    laser_to_camera = RigidTransform(rotation, [0.05, -0.1, 0.02])
    rng = np.random.default_rng(4)
    angles = np.linspace(-80.0, 80.0, 321)
    ranges = np.clip(4.0 + np.cumsum(rng.normal(0, 0.1, angles.size)), 0.5, None)
    ranges[rng.random(angles.size) < 0.1] = np.nan
    scan = _scan(angles, ranges)
    g = laser_to_camera.apply_direction([0.0, 0.0, -1.0])
    assert abs(g[2]) < 1e-12 and abs(g[1]) >= 0.5  # the conditions of the span path
    got = reference_depth(scan, camera, laser_to_camera)
    segments = _segments(scan, laser_to_camera, 0.3)
    np.testing.assert_array_equal(got, _reference_depth_strips(camera, g, segments))
    np.testing.assert_allclose(got, _brute_force(scan, camera, laser_to_camera, (0, 0, -1), 0.3), rtol=1e-5)
    np.testing.assert_allclose(got, _reference_depth_general(camera, g, segments), rtol=1e-6)
    assert np.count_nonzero(got) > got.size // 3
    assert not np.all(got == got[:1])  # the bands are slanted, not whole columns


def test_camera_pitched_down_sees_a_wall_at_analytic_depth(level_rig):
    pitch = np.deg2rad(10.0)
    camera = PinholeCamera(fx=40.0, fy=40.0, cx=31.5, cy=23.5, width=64, height=48)
    # The camera looks 10 degrees down: rotate the level mount about the camera's x axis.
    c, s = np.cos(pitch), np.sin(pitch)
    down = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])  # camera-frame rotation, level -> pitched
    laser_to_camera = RigidTransform(down.T @ level_rig[1].rotation, [0.0, 0.0, 0.0])
    angles = np.linspace(-60.0, 60.0, 481)
    scan = _scan(angles, 5.0 / np.cos(np.deg2rad(angles)))  # the wall x = 5 m (laser frame)
    ref = reference_depth(scan, camera, laser_to_camera)
    # ray d (pitched camera, unit z) in the level camera frame is down @ d; it meets the
    # wall (level z = 5) at mu = 5 / (down @ d)_z, and the depth is mu * d_z = mu.
    rays = camera.pixel_rays()
    mu = 5.0 / (rays @ down.T)[..., 2]
    np.testing.assert_allclose(ref, mu, rtol=1e-5)


def test_nearest_strip_wins_where_strips_overlap(level_rig):
    # The camera is 1.5 m to the laser's right: a near post and the far wall behind it, which
    # the laser sees side by side, overlap in the camera's view.
    camera = PinholeCamera(fx=40.0, fy=40.0, cx=31.5, cy=23.5, width=64, height=48)
    laser_to_camera = RigidTransform(level_rig[1].rotation, [1.5, 0.0, 0.0])
    angles = np.linspace(-40.0, 40.0, 321)
    a = np.deg2rad(angles)
    ranges = np.where(np.abs(angles) < 5.0, 2.0, 8.0 / np.cos(a))
    scan = _scan(angles, ranges)
    got = reference_depth(scan, camera, laser_to_camera)
    np.testing.assert_allclose(
        got, _brute_force(scan, camera, laser_to_camera, (0, 0, -1), 0.3), rtol=1e-5
    )
    # some columns see both the post (depth < 2.1) and the wall; the post must win there
    assert np.any((got[0] > 0) & (got[0] < 2.1))


def test_no_valid_beams_gives_zeros(level_rig):
    camera, laser_to_camera = level_rig
    scan = _scan(np.linspace(-10, 10, 5), np.zeros(5))
    assert not reference_depth(scan, camera, laser_to_camera).any()


def test_scan_behind_the_camera_gives_zeros(level_rig):
    camera, laser_to_camera = level_rig
    angles = np.linspace(150.0, 210.0, 61)  # wrapping through 180 degrees, behind the camera
    scan = _scan(angles, np.full(angles.size, 3.0))
    assert not reference_depth(scan, camera, laser_to_camera).any()


@pytest.mark.parametrize(
    "kwargs", [dict(max_gap=0.0), dict(gravity=(0, 0, 0)), dict(gravity=(1, 0))]
)
def test_bad_parameters_are_rejected(level_rig, kwargs):
    camera, laser_to_camera = level_rig
    with pytest.raises(GeometryError):
        reference_depth(_scan(np.arange(3.0), np.ones(3)), camera, laser_to_camera, **kwargs)


@pytest.mark.parametrize("tilted", [False, True])
def test_scan_depth_images_is_proj_d_and_ref_d(level_rig, tilted):
    camera, laser_to_camera = level_rig
    if tilted:
        laser_to_camera = RigidTransform(
            laser_to_camera.rotation @ rotation_from_rpy(*np.deg2rad([2.0, 4.0, 1.0])),
            laser_to_camera.translation,
        )
    rng = np.random.default_rng(5)
    angles = np.linspace(-70.0, 70.0, 281)
    ranges = np.clip(3.0 + np.cumsum(rng.normal(0, 0.1, angles.size)), 0.5, None)
    ranges[rng.random(angles.size) < 0.1] = 0.0
    scan = _scan(angles, ranges)
    gravity = (0.1, 0.0, -1.0)
    proj, ref = scan_depth_images(scan, camera, laser_to_camera, gravity=gravity, max_gap=0.4)
    np.testing.assert_array_equal(proj, projected_depth(scan, camera, laser_to_camera))
    np.testing.assert_array_equal(
        ref, reference_depth(scan, camera, laser_to_camera, gravity=gravity, max_gap=0.4)
    )
    assert np.count_nonzero(proj) > 20 and np.count_nonzero(ref) > ref.size // 3
    with pytest.raises(GeometryError):
        scan_depth_images(scan, camera, laser_to_camera, max_gap=0.0)


def _random_scans(rng: np.random.Generator, n: int) -> list[LaserScan]:
    """Scans of two beam layouts, one with no valid beam, one with beams behind the camera."""
    scans = []
    for k in range(n):
        angles = np.linspace(-70.0, 70.0, 281) if k % 3 else np.linspace(-100.0, 100.0, 201)
        ranges = np.clip(3.0 + np.cumsum(rng.normal(0, 0.15, angles.size)), 0.5, None)
        ranges[rng.random(angles.size) < 0.15] = np.nan
        scans.append(_scan(angles, ranges))
    scans.append(_scan(np.linspace(-70.0, 70.0, 281), np.full(281, np.nan)))
    return scans


@pytest.mark.parametrize("rig", ["level", "turned", "tilted"])
def test_a_batch_equals_its_scans_one_by_one(level_rig, rig):
    """Per column (level), per row (turned about the optical axis) and per pixel (tilted): each
    scan of a batch, mixed layouts included, gets bit-for-bit what it gets alone."""
    camera, laser_to_camera = level_rig
    if rig == "turned":
        c, s = np.cos(0.3), np.sin(0.3)
        turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        laser_to_camera = RigidTransform(turn @ laser_to_camera.rotation, laser_to_camera.translation)
    elif rig == "tilted":
        tilt = rotation_from_rpy(*np.deg2rad([2.0, 6.0, 1.0]))
        laser_to_camera = RigidTransform(laser_to_camera.rotation @ tilt, laser_to_camera.translation)
    scans = _random_scans(np.random.default_rng(8), 7)
    proj, ref = scan_depth_images_batch(scans, camera, laser_to_camera, max_gap=0.4)
    assert proj.shape == ref.shape == (len(scans), *camera.size)
    assert proj.dtype == ref.dtype == np.float32
    for k, scan in enumerate(scans):
        one_proj, one_ref = scan_depth_images(scan, camera, laser_to_camera, max_gap=0.4)
        np.testing.assert_array_equal(proj[k], one_proj)
        np.testing.assert_array_equal(ref[k], one_ref)
    np.testing.assert_array_equal(proj, projected_depth_batch(scans, camera, laser_to_camera))
    assert np.count_nonzero(ref[:-1]) > ref[:-1].size // 3 and not ref[-1].any() and not proj[-1].any()
    np.testing.assert_allclose(ref[1], _brute_force(scans[1], camera, laser_to_camera, (0, 0, -1), 0.4), rtol=1e-5)


def test_an_empty_batch_gives_empty_images(level_rig):
    camera, laser_to_camera = level_rig
    proj, ref = scan_depth_images_batch([], camera, laser_to_camera)
    assert proj.shape == ref.shape == (0, *camera.size)


def test_a_bridge_joins_the_beams_either_side_of_dropped_ones(level_rig):
    """Dropping every other beam of a wall scan and bridging them gives the full scan's ref-d
    (the chords of a plane lie on it); without the bridge almost nothing is left, and a
    no-return that is not bridged still breaks the polyline."""
    camera, laser_to_camera = level_rig
    angles = np.linspace(-40.0, 40.0, 161)
    a = np.deg2rad(angles)
    full = _scan(angles, 5.0 / (np.cos(a) - 0.3 * np.sin(a)))  # a slanted wall
    dropped = np.zeros(angles.size, bool)
    dropped[1::2] = True
    dropped[:5] = False  # keep the first beams, and lose beams 2-3 to a real no-return below
    ranges = np.where(dropped, np.nan, full.ranges)
    ranges[2:4] = 0.0
    scan = _scan(angles, ranges)
    want = reference_depth(full, camera, laser_to_camera, max_gap=1.0)
    got = reference_depth(scan, camera, laser_to_camera, max_gap=1.0, bridge=dropped)
    # the columns that see between beams 1 and 4 (the laser's left, +y, is the camera's -x)
    azimuth = -np.arctan((np.arange(camera.width) - camera.cx) / camera.fx)
    between = (azimuth > np.deg2rad(angles[1])) & (azimuth < np.deg2rad(angles[4]))
    np.testing.assert_allclose(got[:, ~between], want[:, ~between], rtol=1e-5)
    assert not got[:, between].any() and want[:, between].all()
    assert np.count_nonzero(reference_depth(scan, camera, laser_to_camera, max_gap=1.0)) == 0
    # all-False bridges change nothing, and a batch with bridges equals its scans one by one
    np.testing.assert_array_equal(
        reference_depth(scan, camera, laser_to_camera, bridge=np.zeros(angles.size, bool)),
        reference_depth(scan, camera, laser_to_camera),
    )
    proj, ref = scan_depth_images_batch([full, scan, scan], camera, laser_to_camera, max_gap=1.0,
                                        bridges=[None, dropped, None])
    np.testing.assert_array_equal(ref[1], got)
    np.testing.assert_array_equal(ref[0], want)
    np.testing.assert_array_equal(ref[2], reference_depth(scan, camera, laser_to_camera, max_gap=1.0))
    with pytest.raises(GeometryError, match="bridge mask"):
        reference_depth(scan, camera, laser_to_camera, bridge=dropped[:-1])
    with pytest.raises(GeometryError, match="2 bridge masks for 3 scans"):
        scan_depth_images_batch([full, scan, scan], camera, laser_to_camera, bridges=[None, None])
