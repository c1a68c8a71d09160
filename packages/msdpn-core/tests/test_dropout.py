import numpy as np
import pytest
from msdpn_core.dropout import decimate_scan, random_beam_dropout
from msdpn_core.errors import GeometryError
from msdpn_core.scan import LaserScan


def _hokuyo(seed: int = 0, invalid: float = 0.1) -> LaserScan:
    """A UST-20LX-like scan: 1081 beams over 270 degrees at 0.25 degrees."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.5, 15.0, 1081).astype(np.float32)
    r[rng.random(1081) < invalid] = 0.0  # Hokuyo's no-return
    return LaserScan(r, np.deg2rad(-135.0), np.deg2rad(0.25), 0.02, 20.0)


@pytest.mark.parametrize("keep_ratio", [0.0, 0.1, 0.25, 0.5, 0.77, 0.9, 1.0])
def test_keeps_exactly_the_rounded_share_of_valid_beams(keep_ratio):
    scan = _hokuyo()
    n_valid = int(scan.valid.sum())
    out = random_beam_dropout(scan, keep_ratio, seed=7)
    assert int(out.valid.sum()) == round(keep_ratio * n_valid)
    assert len(out) == len(scan) and out.angle_min == scan.angle_min
    assert out.angle_increment == scan.angle_increment


def test_kept_beams_are_unchanged_dropped_are_nan_and_invalid_stay_as_they_were():
    scan = _hokuyo()
    out = random_beam_dropout(scan, 0.5, seed=3)
    kept = out.valid
    np.testing.assert_array_equal(out.ranges[kept], scan.ranges[kept])
    dropped = scan.valid & ~kept
    assert dropped.any() and np.isnan(out.ranges[dropped]).all()
    np.testing.assert_array_equal(out.ranges[~scan.valid], scan.ranges[~scan.valid])  # still 0.0
    assert not np.any(kept & ~scan.valid)


def test_same_seed_same_beams_other_seed_other_beams():
    scan = _hokuyo()
    a = random_beam_dropout(scan, 0.3, seed=1234)
    b = random_beam_dropout(scan, 0.3, seed=1234)
    c = random_beam_dropout(scan, 0.3, seed=1235)
    np.testing.assert_array_equal(a.valid, b.valid)
    assert not np.array_equal(a.valid, c.valid)


def test_the_kept_beams_are_spread_uniformly():
    scan = _hokuyo(invalid=0.0)
    counts = sum(random_beam_dropout(scan, 0.5, seed=s).valid.astype(int) for s in range(200))
    # 540 of 1081 beams each time (round(540.5) = 540): each beam kept ~100 times of 200, sd ~7
    assert counts.sum() == 200 * 540
    assert counts.min() > 60 and counts.max() < 140
    # the first and second halves of the scan are kept equally often
    assert abs(counts[:540].mean() - counts[541:].mean()) < 3


@pytest.mark.parametrize("keep_ratio", [-0.1, 1.1, np.nan])
def test_keep_ratio_outside_unit_interval_is_rejected(keep_ratio):
    with pytest.raises(GeometryError):
        random_beam_dropout(_hokuyo(), keep_ratio, seed=0)


@pytest.mark.parametrize("seed", [-1, 1.5, "1", True, (), (3, -1), (2, 1.5)])
def test_bad_seed_is_rejected(seed):
    with pytest.raises(GeometryError):
        random_beam_dropout(_hokuyo(), 0.5, seed=seed)


def test_decimate_ust20lx_to_lds01():
    scan = _hokuyo()
    out = decimate_scan(scan, np.deg2rad(1.0))
    assert len(out) == 271  # beams 0, 4, ..., 1080
    assert out.angle_increment == 4 * scan.angle_increment
    np.testing.assert_allclose(out.angles, scan.angles[::4], atol=1e-12)
    np.testing.assert_array_equal(out.ranges, scan.ranges[::4])
    assert (out.range_min, out.range_max) == (scan.range_min, scan.range_max)


def test_decimate_rounds_the_step_to_a_whole_number_of_beams():
    scan = _hokuyo()
    out = decimate_scan(scan, np.deg2rad(0.6))  # 2.4 beams -> every 2nd beam, 0.5 degrees
    assert out.angle_increment == pytest.approx(np.deg2rad(0.5))
    assert len(out) == 541
    assert decimate_scan(scan, np.deg2rad(0.25)).ranges.tolist() == scan.ranges.tolist()


def test_decimate_keeps_the_sign_of_a_negative_increment():
    scan = LaserScan(np.arange(1, 10, dtype=np.float32), 1.0, -0.1, 0.0, 20.0)
    out = decimate_scan(scan, 0.3)
    assert out.angle_increment == pytest.approx(-0.3)
    np.testing.assert_array_equal(out.ranges, [1, 4, 7])


@pytest.mark.parametrize("target", [np.deg2rad(0.1), 0.0, np.inf])
def test_decimate_rejects_finer_or_invalid_targets(target):
    with pytest.raises(GeometryError):
        decimate_scan(_hokuyo(), target)


def test_a_sequence_seed_is_entropy_and_one_integer_seeds_as_itself():
    scan = _hokuyo()
    assert np.array_equal(random_beam_dropout(scan, 0.4, (5,)).valid, random_beam_dropout(scan, 0.4, 5).valid)
    a, b = random_beam_dropout(scan, 0.4, (0, 17)), random_beam_dropout(scan, 0.4, [0, 17])
    assert np.array_equal(a.valid, b.valid)
    assert not np.array_equal(a.valid, random_beam_dropout(scan, 0.4, (0, 18)).valid)
