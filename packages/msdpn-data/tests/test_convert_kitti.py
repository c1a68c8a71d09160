"""``msdpn-data convert kitti``: both layouts, checked against projections computed here, and
the raw layout end to end on real-like sweeps and on real KITTI frames."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.converters.velodyne import (
    SliceConfig,
    find_rings,
    read_kitti_velodyne,
    resample_scan,
    ring_cones,
    simulate_scan,
    slice_mask,
)
from msdpn_data.store import open_store
from msdpn_test_helpers import kitti_nclt as fx
from msdpn_test_helpers import sweeps

COMMITTED, SAMPLE = sweeps.real_samples(__file__)

W, H = fx.KITTI_SIZE


def run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, ["convert", "kitti", *args], catch_exceptions=False)
    return result.exit_code, result.output


def expected_depth(points: np.ndarray, projection: np.ndarray, width: int, height: int) -> np.ndarray:
    """Project ``(N, 3)`` points with a 3x4 ``projection`` (Velodyne -> pixels), keep the nearest."""
    hom = np.c_[points.astype(np.float64), np.ones(len(points))] @ projection.T
    z = hom[:, 2]
    front = z > 1e-6
    u = np.rint(hom[front, 0] / z[front]).astype(int)
    v = np.rint(hom[front, 1] / z[front]).astype(int)
    z = z[front]
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height) & (z >= 0.1) & (z <= 120.0)
    img = np.full((height, width), np.inf)
    np.minimum.at(img, (v[inside], u[inside]), z[inside])
    img[np.isinf(img)] = 0.0
    return img


def expected_scan(ring: int, shift: float) -> np.ndarray:
    """The 1440 ranges a 0.25 deg scan of ring ``ring`` must hold (NaN in the gap)."""
    az_deg = -180.0 + 0.125 + 0.25 * np.arange(1440)
    rho = fx.scene_rho(np.radians(az_deg), fx.ring_wall_x(ring, shift))
    gap = (az_deg >= fx.GAP_DEG[0]) & (az_deg < fx.GAP_DEG[1])
    return np.where(gap, np.nan, rho)


def tr4() -> np.ndarray:
    return np.vstack([fx.KITTI_TR, [0, 0, 0, 1]])


def test_odometry_layout_matches_independent_projection(tmp_path: Path) -> None:
    src = fx.write_kitti_odometry(tmp_path / "src", {"00": 3, "11": 2}, missing_scan=("00", 2))
    code, out = run(str(src), "--out", str(tmp_path / "k.h5"))
    assert code == 0, out
    assert "frames written: 4" in out and "no Velodyne scan for the image" in out
    store = open_store(tmp_path / "k.h5")
    assert len(store) == 4
    proj = fx.KITTI_P2 @ tr4()
    for frame in store:
        seq, i = frame.sequence, int(frame.key)
        seq_dir = src / "sequences" / seq
        assert frame.split == {"00": "train", "11": "test"}[seq]
        assert frame.timestamp == pytest.approx(0.1036 * i)
        png = cv2.imread(str(seq_dir / "image_2" / f"{i:06d}.png"))[:, :, ::-1]
        np.testing.assert_array_equal(frame.rgb, png)
        cloud = np.fromfile(seq_dir / "velodyne" / f"{i:06d}.bin", dtype="<f4").reshape(-1, 4)
        want = expected_depth(cloud[:, :3], proj, W, H)
        assert (want > 0).sum() > 1000
        np.testing.assert_array_equal(frame.depth > 0, want > 0)
        np.testing.assert_allclose(frame.depth, want, atol=6e-4)
        # the scan: the 0.2 deg ring (index 8), nearest point per 0.25 deg bin
        scan = frame.scan
        assert len(scan) == 1440
        assert scan.angle_min == pytest.approx(np.radians(-179.875))
        assert scan.angle_increment == pytest.approx(np.radians(0.25))
        np.testing.assert_allclose(scan.ranges, expected_scan(8, 0.5 * i), rtol=1e-5)
        # laser_to_camera: Velodyne -> rectified camera 2 = K2^-1 P2 Tr
        k2 = fx.KITTI_P2[:, :3]
        t = np.eye(4)
        t[:3, 3] = np.linalg.solve(k2, fx.KITTI_P2[:, 3])
        np.testing.assert_allclose(frame.laser_to_camera.matrix, t @ tr4(), atol=1e-9)
        assert (frame.camera.width, frame.camera.height) == (W, H)
        np.testing.assert_allclose(frame.camera.K, k2, atol=1e-9)


def test_raw_layout_matches_independent_projection(tmp_path: Path) -> None:
    date = fx.write_kitti_raw(tmp_path / "src", 2)
    code, out = run(str(tmp_path / "src"), "--out", str(tmp_path / "r.zarr"))
    assert code == 0, out
    store = open_store(tmp_path / "r.zarr")
    assert len(store) == 2 and {f.sequence for f in store} == {"2011_09_26_drive_0001"}
    rect = np.eye(4)
    rect[:3, :3] = fx.RAW_R_RECT_00
    velo = np.eye(4)
    velo[:3, :3], velo[:3, 3] = fx.RAW_VELO_R, fx.RAW_VELO_T
    proj = fx.KITTI_P2 @ rect @ velo
    drive = date / "2011_09_26_drive_0001_sync"
    for i, frame in enumerate(store):
        assert frame.split == "train"
        cloud = read_kitti_velodyne(drive / "velodyne_points" / "data" / f"{i:010d}.bin")
        want = expected_depth(cloud[:, :3], proj, W, H)
        np.testing.assert_allclose(frame.depth, want, atol=6e-4)
        np.testing.assert_allclose(frame.scan.ranges, expected_scan(8, 0.5 * i), rtol=1e-5)
    t0 = np.datetime64("2011-09-26T13:02:25.000964389", "ns").astype(np.int64) / 1e9
    assert store[1].timestamp == pytest.approx(t0 + 0.103, abs=1e-6)


def test_slice_elevation_and_resolution_options(tmp_path: Path) -> None:
    src = fx.write_kitti_odometry(tmp_path / "src", {"00": 1})
    code, out = run(str(src), "--out", str(tmp_path / "k.h5"), "--slice-elevation", "-2.2",
                    "--scan-resolution", "0.5", "--scan-fov", "180")
    assert code == 0, out
    scan = open_store(tmp_path / "k.h5")[0].scan
    assert len(scan) == 360 and scan.angle_min == pytest.approx(np.radians(-89.75))
    # ring -2 deg (index 4); each 0.5 deg bin holds two cloud azimuths and keeps the nearer
    az = np.radians(-90.0 + 0.125 + 0.25 * np.arange(720))
    rho = fx.scene_rho(az, fx.ring_wall_x(4)).reshape(360, 2).min(axis=1)
    np.testing.assert_allclose(scan.ranges, rho, rtol=1e-5)


def test_lasers_firing_above_the_origin(tmp_path: Path) -> None:
    """Rings fired from 0.12 m up: seen from the origin their elevation changes with range, and
    another ring looks nearest the plane; the fitted cones find the right one, and its apex
    raises the laser frame."""
    src = fx.write_kitti_odometry(tmp_path / "src", {"00": 1})
    fx.velodyne_cloud(height=0.12).tofile(src / "sequences" / "00" / "velodyne" / "000000.bin")
    code, out = run(str(src), "--out", str(tmp_path / "k.h5"))
    assert code == 0, out
    store = open_store(tmp_path / "k.h5")
    frame = store[0]
    assert store.sequences["00"].provenance["slice_height_m"] == pytest.approx(0.12, abs=0.005)
    np.testing.assert_allclose(frame.scan.ranges, expected_scan(8, 0.0), rtol=1e-5)
    k2 = fx.KITTI_P2[:, :3]
    t = np.eye(4)
    t[:3, 3] = np.linalg.solve(k2, fx.KITTI_P2[:, 3])
    up = np.eye(4)
    up[2, 3] = 0.12
    np.testing.assert_allclose(frame.laser_to_camera.matrix, t @ tr4() @ up, atol=1e-6)
    # seen from the origin (--slice-height 0) another ring is nearest the plane
    code, out = run(str(src), "--out", str(tmp_path / "k0.h5"), "--slice-height", "0")
    assert code == 0, out
    mixed = open_store(tmp_path / "k0.h5")[0].scan.ranges
    assert not np.allclose(mixed, expected_scan(8, 0.0), rtol=1e-5, equal_nan=True)


def test_split_override_and_unassigned_sequence(tmp_path: Path) -> None:
    src = fx.write_kitti_odometry(tmp_path / "src", {"00": 1, "11": 1})
    code, out = run(str(src), "--out", str(tmp_path / "a.h5"), "--split", "val=00", "--split", "train=11")
    assert code == 0, out
    assert {f.sequence: f.split for f in open_store(tmp_path / "a.h5")} == {"00": "val", "11": "train"}
    code, out = run(str(src), "--out", str(tmp_path / "b.h5"), "--split", "train=00")
    assert code == 1 and "11: sequence has no split" in out
    code, out = run(str(src), "--out", str(tmp_path / "c.h5"), "--sequences", "11")
    assert code == 0 and [f.sequence for f in open_store(tmp_path / "c.h5")] == ["11"]


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("truncate", "000000.bin: 17 bytes is not a multiple of 16"),
        ("empty", "000000.bin: Velodyne scan has no points"),
        ("no_velodyne_dir", "velodyne: Velodyne (velodyne) folder not found"),
        ("no_calib", "calib.txt: calibration calib.txt not found"),
        ("image_size", "000001.png: image is 376x1241"),
        ("foreign_calib", "principal point (609.6, 172.9) lies outside the 150x600 (HxW) image"),
        ("shuffled", "000000.bin: splits into"),
    ],
)
def test_one_line_errors(tmp_path: Path, damage: str, message: str) -> None:
    src = fx.write_kitti_odometry(tmp_path / "src", {"00": 2})
    seq = src / "sequences" / "00"
    if damage == "truncate":
        (seq / "velodyne" / "000000.bin").write_bytes(b"\0" * 17)
    elif damage == "empty":
        (seq / "velodyne" / "000000.bin").write_bytes(b"")
    elif damage == "no_velodyne_dir":
        for p in (seq / "velodyne").iterdir():
            p.unlink()
        (seq / "velodyne").rmdir()
    elif damage == "no_calib":
        (seq / "calib.txt").unlink()
    elif damage == "image_size":
        cv2.imwrite(str(seq / "image_2" / "000001.png"), fx.noise_image(1241, 376, seed=3))
    elif damage == "foreign_calib":
        for i in range(2):
            cv2.imwrite(str(seq / "image_2" / f"{i:06d}.png"), fx.noise_image(600, 150, seed=i))
    elif damage == "shuffled":  # not laser by laser, as KITTI stores a sweep
        np.random.default_rng(0).permutation(fx.velodyne_cloud()).tofile(seq / "velodyne" / "000000.bin")
    code, out = run(str(src), "--out", str(tmp_path / "k.h5"))
    assert code == 1
    lines = out.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], out


def test_raw_rectified_size_must_match_images(tmp_path: Path) -> None:
    fx.write_kitti_raw(tmp_path / "src", 1, rect_size=(1224, 370))
    code, out = run(str(tmp_path / "src"), "--out", str(tmp_path / "r.h5"))
    assert code == 1
    assert "S_rect_02" in out and "rectified size 370x1224 does not match the image" in out


def test_frame_without_valid_scan_is_skipped_and_progress_shown(tmp_path: Path) -> None:
    src = fx.write_kitti_odometry(tmp_path / "src", {"00": 2})
    far = fx.velodyne_cloud() * np.float32(15.0)  # every return beyond the 120 m range limit
    far.tofile(src / "sequences" / "00" / "velodyne" / "000001.bin")
    result = CliRunner().invoke(main, ["convert", "kitti", str(src), "--out", str(tmp_path / "k.h5"), "--progress"])
    assert result.exit_code == 0, result.output
    assert "frames written: 1" in result.output and "1  2D scan has no valid return" in result.output
    assert "00: 100%" in result.stderr and "2/2" in result.stderr  # the tqdm bar
    assert [f.key for f in open_store(tmp_path / "k.h5")] == ["000000"]


def test_missing_source_layout(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    code, out = run(str(tmp_path / "empty"), "--out", str(tmp_path / "k.h5"))
    assert code == 1 and "not a KITTI layout" in out
    code, out = run(str(tmp_path / "nowhere"), "--out", str(tmp_path / "k.h5"))
    assert code == 1 and "KITTI source folder not found" in out


def test_ring_recovery_and_nearest_point_rule() -> None:
    cloud = fx.velodyne_cloud()
    config = SliceConfig()
    ring = find_rings(cloud, config)
    rings = len(fx.RING_ELEVATIONS)
    np.testing.assert_array_equal(ring, np.repeat(np.arange(rings), len(cloud) // rings))
    np.testing.assert_allclose(ring_cones(cloud, ring, config)[1], fx.RING_ELEVATIONS, atol=0.02)
    # the nearest ring wins: the 0.2 deg ring (index 8) from half-way to its neighbours,
    # -0.15 to 0.6 deg; above the top ring, the top ring
    for target, k in [(-0.14, 8), (0.0, 8), (0.59, 8), (-0.16, 7), (0.61, 9), (5.0, rings - 1)]:
        np.testing.assert_array_equal(slice_mask(cloud, SliceConfig(elevation_deg=target)), ring == k)
    # bins are [a - 45, a + 45) deg: two points in [0, 90), the nearer wins; (0, 2) opens
    # [90, 180); empty bins are no-returns
    pts = np.array([[5.0, 0.0, 0.0], [3.0, 0.001, 0.0], [0.0, 2.0, 0.0]])
    scan = resample_scan(pts, SliceConfig(resolution_deg=90.0))
    assert len(scan) == 4
    np.testing.assert_allclose(scan.angles, np.radians([-135, -45, 45, 135]))
    np.testing.assert_allclose(scan.ranges, [np.nan, np.nan, 3.0, 2.0], rtol=1e-6)
    with pytest.raises(Exception, match="no finite points"):
        simulate_scan(np.full((3, 4), np.nan, dtype=np.float32), SliceConfig(), source="x.bin")


def _raw_scans_meet_the_targets(store_path: Path, clouds: list[np.ndarray]) -> None:
    """Each stored scan is the ring nearest 0 deg of its cloud, resampled, and at least half valid."""
    store = open_store(store_path)
    assert len(store) == len(clouds)
    for frame, cloud in zip(store, clouds, strict=True):
        scan = frame.scan
        assert np.isfinite(scan.ranges).mean() >= 0.5
        np.testing.assert_array_equal(scan.ranges, simulate_scan(cloud, SliceConfig()).ranges)


def test_real_like_drive_end_to_end(tmp_path: Path) -> None:
    """Four frames of a drive down the real-like street (sweeps 6-9; on sweep 8 the elevation
    histogram left a 57-point sliver nearest 0 deg): every scan is the one laser nearest 0 deg."""
    drive = [sweeps.hdl64_sweep(6 + i) for i in range(4)]
    fx.write_kitti_raw(tmp_path / "src", len(drive), clouds=lambda i: drive[i].points)
    code, out = run(str(tmp_path / "src"), "--out", str(tmp_path / "r.h5"))
    assert code == 0, out
    lasers = sweeps.hdl64_lasers()
    k = int(np.argmin(np.abs(lasers.elevation_deg)))
    store = open_store(tmp_path / "r.h5")
    for frame, sweep in zip(store, drive, strict=True):
        want = resample_scan(sweep.points[sweep.laser == k], SliceConfig()).ranges
        np.testing.assert_array_equal(frame.scan.ranges, want)
        assert np.isfinite(want).mean() > 0.8
    apex = lasers.height[k] - lasers.ahead[k] * np.tan(np.radians(lasers.elevation_deg[k]))
    provenance = store.sequences["2011_09_26_drive_0001"].provenance
    assert provenance["slice_height_m"] == pytest.approx(apex, abs=0.005)
    options = store.attrs_all["options"]
    assert options["slice_seam_deg"] == 0.0 and options["slice_lasers"] == 64


def test_committed_real_frame_end_to_end(tmp_path: Path) -> None:
    """The committed real sweep and calibration in the raw layout (with a synthetic image)."""
    image = tmp_path / "image.png"
    cv2.imwrite(str(image), fx.noise_image(W, H, seed=0))
    sweep = COMMITTED / "0000000000.bin.gz"
    sweeps.lay_out_kitti_raw(tmp_path / "src", COMMITTED, [image], [sweep])
    code, out = run(str(tmp_path / "src"), "--out", str(tmp_path / "r.h5"))
    assert code == 0, out
    _raw_scans_meet_the_targets(tmp_path / "r.h5", [sweeps.read_velodyne_gz(sweep)])
    store = open_store(tmp_path / "r.h5")
    provenance = store.sequences["2011_09_26_drive_0001"].provenance
    assert provenance["slice_height_m"] == pytest.approx(0.2065, abs=0.001)
    assert 14_000 < np.count_nonzero(store[0].depth) < 18_000  # about 16k points land in the image


@pytest.mark.skipif(SAMPLE is None or not SAMPLE.is_dir(),
                    reason="shared real KITTI sample not found: set MSDPN_SHARED_DATA or put it at "
                           "<repository root>/../shared/data")
def test_shared_real_frames_end_to_end(tmp_path: Path) -> None:
    """The five shared real frames, images and sweeps, in the raw layout."""
    frames = SAMPLE / "frames"
    images = sorted((frames / "image_02" / "data").glob("*.png"))
    scans = sorted((frames / "velodyne_points" / "data").glob("*.bin"))
    sweeps.lay_out_kitti_raw(tmp_path / "src", SAMPLE, images, scans)
    code, out = run(str(tmp_path / "src"), "--out", str(tmp_path / "r.zarr"))
    assert code == 0, out
    assert "frames written: 5" in out
    _raw_scans_meet_the_targets(tmp_path / "r.zarr", [read_kitti_velodyne(p) for p in scans])
    store = open_store(tmp_path / "r.zarr")
    for frame, png in zip(store, images, strict=True):
        np.testing.assert_array_equal(frame.rgb, cv2.imread(str(png))[:, :, ::-1])
        assert 14_000 < np.count_nonzero(frame.depth) < 18_000
    assert store[1].timestamp - store[0].timestamp == pytest.approx(0.1)
