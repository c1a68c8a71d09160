"""``msdpn-data convert kitti-dc``: the benchmark's two layouts, written from the shared real KITTI
frames (msdpn_test_helpers.kitti_dc), checked against the PNGs and scans they were made from."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_core.calibration.kitti import read_kitti_raw_calibration
from msdpn_core.lines import NO_RING
from msdpn_data.cli import main
from msdpn_data.converters.velodyne import SliceConfig, read_kitti_velodyne, simulate_scan
from msdpn_data.depth_encoding import decode_kitti_depth, encode_kitti_depth
from msdpn_data.files import SourceFormatError, read_kitti_depth_png
from msdpn_data.store import open_store
from msdpn_data.store.verify import verify_store
from msdpn_test_helpers import kitti_dc, sweeps

_, SAMPLE = sweeps.real_samples(__file__)
pytestmark = pytest.mark.skipif(SAMPLE is None or not SAMPLE.is_dir(),
                                reason="shared real KITTI sample not found: set MSDPN_SHARED_DATA or put "
                                       "it at <repository root>/../shared/data")
TRAIN, VAL = "2011_09_26_drive_0001", "2011_09_26_drive_0002"
CROPPED = f"{VAL}_image_02_cropped"


def convert(src: Path, out: Path, *args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, ["convert", "kitti-dc", str(src), "--out", str(out), *args],
                                catch_exceptions=False)
    return result.exit_code, result.output


@pytest.fixture(scope="module")
def layout(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return kitti_dc.write_kitti_dc(tmp_path_factory.mktemp("kitti-dc"), SAMPLE)  # type: ignore[arg-type]


def copy_of(layout: Path, dest: Path) -> Path:
    shutil.copytree(layout, dest)
    return dest


def annotated(src: Path, split: str, drive: str, key: str) -> Path:
    return src / "data_depth_annotated" / split / f"{drive}_sync" / "proj_depth" / "groundtruth" / "image_02" / f"{key}.png"


def velodyne_raw(src: Path, split: str, drive: str, key: str) -> Path:
    return src / "data_depth_velodyne" / split / f"{drive}_sync" / "proj_depth" / "velodyne_raw" / "image_02" / f"{key}.png"


def test_both_layouts_convert(layout: Path, tmp_path: Path) -> None:
    code, out = convert(layout, tmp_path / "dc.h5", "--raw", str(layout / "raw"))
    assert code == 0, out
    assert "frames written: 9" in out
    store = open_store(tmp_path / "dc.h5")
    assert store.attrs["dataset"] == "kitti-dc" and store.attrs["depth_units"] == "m"
    assert {s: len(store.indices(split=s)) for s in store.split_names} == {"train": 3, "val": 3,
                                                                          "val_selection_cropped": 3}
    assert list(store.sequences) == [TRAIN, VAL, CROPPED]
    date = layout / "raw" / "2011_09_26"
    calib = read_kitti_raw_calibration(date / "calib_cam_to_cam.txt", date / "calib_velo_to_cam.txt")
    for info in store.sequences.values():
        assert info.lidar["rings"] is True and info.lidar["slice"] == "rings" and info.lidar["lasers"] == 64
        assert info.lidar_to_camera.allclose(calib.velo_to_camera(2))
        assert info.provenance["slice_height_m"] == pytest.approx(0.2065, abs=0.001)
    assert store.sequences[TRAIN].camera == calib.camera(2, 1242, 375)
    cam = store.sequences[CROPPED].camera
    assert cam.size == kitti_dc.CROP and cam.cx == pytest.approx(calib.camera(2, 1242, 375).cx - 13, abs=1e-4)
    frames = {(f.sequence, f.key): f for f in store}
    for (seq, key), frame in frames.items():
        if seq == CROPPED:
            continue
        split = frame.split
        gt = read_kitti_depth_png(annotated(layout, split, seq, key))
        lidar = read_kitti_depth_png(velodyne_raw(layout, split, seq, key))
        np.testing.assert_allclose(frame.depth, gt, atol=5e-4)  # the annotated depth, to the millimetre
        np.testing.assert_allclose(frame.lidar_depth, lidar, atol=5e-4)
        assert (frame.depth > 0).sum() > (frame.lidar_depth > 0).sum() > 14_000  # denser than one sweep
        assert (frame.lidar_ring[lidar > 0] != NO_RING).all()  # every pixel's ring found
        assert np.unique(frame.lidar_ring[lidar > 0]).tolist() == list(range(46))
        cloud = read_kitti_velodyne(layout / "raw" / "2011_09_26" / f"{seq}_sync" / "velodyne_points" / "data" / f"{key}.bin")
        np.testing.assert_array_equal(frame.scan.ranges, simulate_scan(cloud, SliceConfig()).ranges)
        assert frame.timestamp == pytest.approx(1317042145.0 + int(key) / 10)
    for key in kitti_dc.ANNOTATED:  # the crop holds the same frame: the same rings on the same pixels
        full, crop = frames[(VAL, key)], frames[(CROPPED, key)]
        np.testing.assert_array_equal(crop.lidar_ring, kitti_dc.crop(full.lidar_ring))
        np.testing.assert_array_equal(crop.lidar_depth, kitti_dc.crop(full.lidar_depth))
        np.testing.assert_array_equal(crop.depth, kitti_dc.crop(full.depth))
        np.testing.assert_array_equal(crop.rgb, kitti_dc.crop(full.rgb))
    assert verify_store(tmp_path / "dc.h5")[1] == []


def test_without_raw_scans_the_slice_comes_from_pitch_bins(layout: Path, tmp_path: Path) -> None:
    src = copy_of(layout, tmp_path / "src")
    for drive in (TRAIN, VAL):
        shutil.rmtree(src / "raw" / "2011_09_26" / f"{drive}_sync" / "velodyne_points")
    code, out = convert(src, tmp_path / "dc.zarr", "--raw", str(src / "raw"), "--splits", "val", "--workers", "2")
    assert code == 0, out
    store = open_store(tmp_path / "dc.zarr")
    info = store.sequences[VAL]
    assert info.lidar["rings"] is False and info.lidar["slice"] == "pitch-bins"
    assert info.laser_to_camera.allclose(info.lidar_to_camera)  # the Velodyne's frame, not raised
    for frame in store:
        assert frame.lidar_ring is None
        assert frame.scan.valid.sum() > 150  # about a quarter of the turn is in the image
        png = read_kitti_depth_png(velodyne_raw(src, "val", VAL, frame.key))  # what it was cut from
        np.testing.assert_allclose(frame.scan.ranges, pitch_bin_scan(png, info), rtol=1e-6, equal_nan=True)
    assert verify_store(tmp_path / "dc.zarr")[1] == []


def pitch_bin_scan(lidar: np.ndarray, info) -> np.ndarray:  # noqa: ANN001
    """The slice written out here: every pixel back-projected and moved into the Velodyne frame,
    64 pitch bins of the frame (ceil), the bin of 0 deg, and per 0.25 deg of azimuth the nearest
    horizontal range."""
    v, u = np.nonzero(lidar > 0.1)
    z = lidar[v, u].astype(np.float64)
    cam = (np.linalg.inv(info.camera.K) @ (np.vstack([u, v, np.ones_like(u)]) * z)).T
    velo = (np.linalg.inv(info.lidar_to_camera.matrix) @ np.c_[cam, np.ones(len(cam))].T)[:3].T
    pitch = np.arcsin(velo[:, 2] / np.linalg.norm(velo, axis=1))
    step = (pitch.max() - pitch.min()) / 64.0
    label = np.ceil((pitch - pitch.min()) / step)
    pts = velo[label == np.ceil((0.0 - pitch.min()) / step)]
    ranges = np.full(1440, np.inf)
    beam = np.floor((np.degrees(np.arctan2(pts[:, 1], pts[:, 0])) + 180.0) / 0.25).astype(int) % 1440
    np.minimum.at(ranges, beam, np.hypot(pts[:, 0], pts[:, 1]))
    return np.where(np.isinf(ranges), np.nan, ranges)


def test_cropped_alone_without_calibration(layout: Path, tmp_path: Path) -> None:
    (tmp_path / "raw").mkdir()
    code, out = convert(layout, tmp_path / "c.h5", "--splits", "val_selection_cropped", "--raw", str(tmp_path / "raw"))
    assert code == 0, out
    store = open_store(tmp_path / "c.h5")
    info = store.sequences[CROPPED]
    assert info.lidar["lidar_to_camera"] is None and info.lidar["slice"] == "pitch-bins"
    np.testing.assert_allclose(info.laser_to_camera.apply(np.array([[10.0, 0, 0], [0, 0, 1.0]])),
                               [[0, 0, 10.0], [0, -1.0, 0]])  # the camera's frame, x forward, z up
    assert "no raw timestamps" in info.provenance["timestamps"] and store[0].timestamp == pytest.approx(0.1)
    assert all(f.scan.valid.sum() > 100 for f in store)


def test_kitti_depth_encoding_round_trips(tmp_path: Path) -> None:
    depth = np.random.default_rng(0).uniform(0.0, 200.0, (40, 50))
    depth[::7] = 0.0
    raw = encode_kitti_depth(depth)
    assert raw.dtype == np.uint16 and (raw[::7] == 0).all()
    np.testing.assert_allclose(decode_kitti_depth(raw), depth, atol=1 / 512 + 1e-5)
    exact = np.arange(1, 65536, dtype=np.uint16).reshape(257, 255)
    np.testing.assert_array_equal(encode_kitti_depth(decode_kitti_depth(exact)), exact)  # every code
    cv2.imwrite(str(tmp_path / "d.png"), raw)
    np.testing.assert_array_equal(read_kitti_depth_png(tmp_path / "d.png"), decode_kitti_depth(raw))
    assert encode_kitti_depth(np.array([[np.nan, np.inf, 300.0]])).tolist() == [[0, 0, 65535]]


@pytest.mark.parametrize("damage", ["8-bit", "wrong size", "missing pair"])
def test_a_bad_png_is_one_line_naming_it(layout: Path, tmp_path: Path, damage: str) -> None:
    src = copy_of(layout, tmp_path / "src")
    png = velodyne_raw(src, "train", TRAIN, "0000000002")
    if damage == "8-bit":
        png = annotated(src, "train", TRAIN, "0000000002")
        cv2.imwrite(str(png), np.full((375, 1242), 9, np.uint8))
        needle = "must be a 16-bit single-channel PNG of 1/256 m, got 8-bit uint8"
    elif damage == "wrong size":
        cv2.imwrite(str(png), np.full((370, 1224), 900, np.uint16))
        needle = "KITTI depth is 370x1224, but its image is 375x1242 (HxW)"
    else:
        png.unlink()
        needle = "velodyne_raw PNG of the annotated frame"
    code, out = convert(src, tmp_path / "x.h5", "--raw", str(src / "raw"), "--splits", "train")
    lines = out.strip().splitlines()
    assert code == 1 and len(lines) == 1 and lines[0].startswith("error: "), out
    assert str(png) in lines[0] and needle in lines[0], lines[0]
    with pytest.raises(SourceFormatError):
        read_kitti_depth_png(annotated(src, "train", TRAIN, "0000000001"), (10, 10))


def test_layout_and_split_errors(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    code, out = convert(tmp_path / "empty", tmp_path / "x.h5")
    assert code == 1 and "no KITTI depth completion layout" in out
    code, out = convert(tmp_path / "empty", tmp_path / "x.h5", "--splits", "test")
    assert code == 1 and "test: not a split of the benchmark" in out
