import numpy as np
import pytest
from msdpn_core.errors import GeometryError
from msdpn_core.scan import LaserScan


def _scan(ranges, **kw) -> LaserScan:
    args = dict(angle_min=-np.pi / 2, angle_increment=np.pi / 2, range_min=0.1, range_max=10.0)
    return LaserScan(np.asarray(ranges, dtype=np.float32), **{**args, **kw})


@pytest.mark.parametrize(
    "value, why",
    [
        (np.nan, "REP-117 NaN"),
        (np.inf, "REP-117 +inf: out of range"),
        (-np.inf, "REP-117 -inf: too close"),
        (0.0, "Hokuyo bags: 0"),
        (10.0, "simulators: exactly range_max"),
        (12.0, "beyond range_max"),
        (0.05, "below range_min"),
        (-1.0, "negative"),
    ],
)
def test_every_no_return_encoding_is_invalid(value, why):
    scan = _scan([2.0, value, 3.0])
    np.testing.assert_array_equal(scan.valid, [True, False, True], err_msg=why)
    assert scan.points().shape == (2, 3)
    assert np.isnan(scan.points(keep_invalid=True)[1]).all()


def test_range_limits_are_half_open():
    scan = _scan([0.1, 9.999, 10.0])
    np.testing.assert_array_equal(scan.valid, [True, True, False])


def test_zero_is_no_return_even_when_range_min_is_zero():
    scan = _scan([0.0, 1.0, 2.0], range_min=0.0)
    np.testing.assert_array_equal(scan.valid, [False, True, True])


def test_angles_and_points_follow_ros_semantics():
    scan = _scan([1.0, 2.0, 3.0])  # beams at -90, 0, +90 degrees, counter-clockwise about +z
    np.testing.assert_allclose(scan.angles, [-np.pi / 2, 0.0, np.pi / 2])
    assert scan.angle_max == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(scan.points(), [[0, -1, 0], [2, 0, 0], [0, 3, 0]], atol=1e-6)


def test_masked_keeps_layout_and_marks_nan():
    scan = _scan([1.0, 2.0, 3.0])
    m = scan.masked(np.array([True, False, True]))
    assert len(m) == 3 and np.isnan(m.ranges[1]) and m.ranges[2] == 3.0
    with pytest.raises(GeometryError):
        scan.masked(np.array([True, False]))


def test_mirrored_negates_y_and_keeps_increment_sign():
    scan = LaserScan(np.array([1.0, 2.0, 3.0], np.float32), -0.2, 0.1, 0.0, 10.0)
    m = scan.mirrored()
    assert m.angle_increment == scan.angle_increment
    np.testing.assert_allclose(m.points()[::-1], scan.points() * [1, -1, 1], atol=1e-6)


def test_ranges_are_read_only_float32():
    scan = _scan([1.0, 2.0, 3.0])
    assert scan.ranges.dtype == np.float32
    with pytest.raises(ValueError):
        scan.ranges[0] = 5.0


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(ranges=np.zeros((2, 2))),
        dict(ranges=np.zeros(0)),
        dict(angle_increment=0.0),
        dict(angle_min=np.nan),
        dict(range_min=-1.0),
        dict(range_min=5.0, range_max=5.0),
    ],
)
def test_invalid_scans_are_rejected(kwargs):
    base = dict(
        ranges=np.ones(3), angle_min=0.0, angle_increment=0.1, range_min=0.0, range_max=10.0
    )
    with pytest.raises(GeometryError):
        LaserScan(**{**base, **kwargs})
