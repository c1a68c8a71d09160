"""``msdpn-data convert nclt``: checked against the devkit's projection chain written out here."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_core.camera import PinholeCamera
from msdpn_data.cli import main
from msdpn_data.converters.nclt import (
    HOKUYOS,
    hokuyo_scan,
    read_hokuyo,
    read_u2d_map,
    rotate_camera,
    rotate_image,
    upright_rotation,
)
from msdpn_data.store import open_store
from msdpn_test_helpers import compare as cm
from msdpn_test_helpers import kitti_nclt as fx

W, H = fx.NCLT_SIZE  # raw (unrotated) image: 202 x 154
DATES = {"2012-01-08": 3, "2012-01-15": 3}
X_BODY_VEL = np.array([0.002, -0.004, -0.957, 0.807, 0.166, -90.703])


def run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, ["convert", "nclt", *args], catch_exceptions=False)
    return result.exit_code, result.output


def devkit_body_to_camera() -> np.ndarray:
    """``T_c_body = inv(T_lb3_c) inv(T_body_lb3)``, as project_vel_to_cam.py builds it."""
    return np.linalg.inv(fx.ssc_to_homo(fx.NCLT_X_LB3_C5)) @ np.linalg.inv(fx.ssc_to_homo(fx.X_BODY_LB3))


def raw_pixels(points_body: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous ``(u, v)`` in the undistorted, unrotated image and depth z."""
    hom = devkit_body_to_camera() @ np.c_[points_body, np.ones(len(points_body))].T
    im = fx.nclt_k() @ hom[:3]
    return im[0] / im[2], im[1] / im[2], hom[2]


def expected_depth(points_body: np.ndarray) -> np.ndarray:
    """Ground truth in the image rotated clockwise: raw pixel (u, v) goes to (H - 1 - v, u)."""
    u, v, z = raw_pixels(points_body)
    ur, vr = np.rint(H - 1 - v).astype(int), np.rint(u).astype(int)
    ok = (z > 0.1) & (ur >= 0) & (ur < H) & (vr >= 0) & (vr < W)
    img = np.full((W, H), np.inf)
    np.minimum.at(img, (vr[ok], ur[ok]), z[ok])
    img[np.isinf(img)] = 0.0
    return img


def undistorted(raw_bgr: np.ndarray) -> np.ndarray:
    """The fixture's U2D map is a shift: undistorted (r, c) = distorted (r + 1, c + 2), else 0."""
    dc, dr = fx.U2D_SHIFT
    out = np.zeros_like(raw_bgr)
    out[: H - dr, : W - dc] = raw_bgr[dr:, dc:]
    return out


def paint_laser_centre(src: Path, date: str, index: int) -> tuple[int, int]:
    """Paint white where the Hokuyo's straight-ahead return lands in the distorted image."""
    p_laser = np.array([fx.WALL_X_BODY - fx.X_BODY_H30[0], 0.0, 0.0, 1.0])
    p_body = (fx.ssc_to_homo(fx.X_BODY_H30) @ p_laser)[:3]
    u, v, _ = raw_pixels(p_body[None])
    col, row = int(np.rint(u[0])) + fx.U2D_SHIFT[0], int(np.rint(v[0])) + fx.U2D_SHIFT[1]
    path = sorted((src / date / "lb3" / "Cam5").glob("*.tiff"))[index]
    img = cv2.imread(str(path))
    img[row, col] = 255
    cv2.imwrite(str(path), img)
    return row, col


def test_conversion_matches_devkit_projection(tmp_path: Path) -> None:
    src = fx.write_nclt(tmp_path / "src", DATES, scan_gap_frame=1)
    paint_laser_centre(src, "2012-01-08", 0)
    code, out = run(str(src), "--out", str(tmp_path / "n.h5"), "--dates", "2012-01-08,2012-01-15")
    assert code == 0, out
    assert "frames written: 4" in out and "2  no hokuyo_30m.bin scan within 12.5 ms" in out
    # the frame check: the Hokuyo lies on the cloud read in the body frame, not the Velodyne frame
    note = next(line for line in out.splitlines() if line.startswith("velodyne_sync frame check (2012-01-08"))
    body_gap, velo_gap = (float(x.split(" m")[0]) for x in note.split("a median ")[1].split(" m from")[0:1]
                          + [note.split("body frame, ")[1]])
    assert body_gap < 0.11 and velo_gap > 1.0 and "fits better" not in note
    store = open_store(tmp_path / "n.h5")
    assert len(store) == 4
    gt = expected_depth(fx.velodyne_sync_points())
    assert (gt > 0).sum() > 500
    wall = fx.h30_wall_ranges()
    for frame in store:
        assert frame.split == {"2012-01-08": "train", "2012-01-15": "test"}[frame.sequence]
        assert frame.timestamp == pytest.approx(int(frame.key) * 1e-6)
        tiff = sorted((src / frame.sequence / "lb3" / "Cam5").glob("*.tiff"))
        raw = cv2.imread(str(next(p for p in tiff if p.stem == frame.key)))
        want_rgb = np.rot90(undistorted(raw), k=-1)[:, :, ::-1]  # clockwise, BGR -> RGB
        np.testing.assert_array_equal(frame.rgb, want_rgb)
        # intrinsics of the clockwise-rotated image
        k = fx.nclt_k()
        assert (frame.camera.width, frame.camera.height) == (H, W)
        np.testing.assert_allclose(
            frame.camera.K, [[k[1, 1], 0, H - 1 - k[1, 2]], [0, k[0, 0], k[0, 2]], [0, 0, 1]], atol=1e-9
        )
        np.testing.assert_array_equal(frame.depth > 0, gt > 0)
        np.testing.assert_allclose(frame.depth, gt, atol=6e-4 + 1e-4)  # 5 mm quantised points
        # the scan: raw values back to metres, beams at -135 + 0.25 i deg, 0 = no return
        assert len(frame.scan) == 1081
        assert frame.scan.angle_min == pytest.approx(np.radians(-135.0))
        assert frame.scan.angle_increment == pytest.approx(np.radians(0.25))
        ok = wall > 0
        np.testing.assert_array_equal(frame.scan.valid, ok)
        np.testing.assert_allclose(frame.scan.ranges[ok], wall[ok], atol=0.0026)
        # laser_to_camera agrees with the devkit chain through the body frame
        pts_l = frame.scan.points()
        pts_b = (fx.ssc_to_homo(fx.X_BODY_H30) @ np.c_[pts_l, np.ones(len(pts_l))].T).T[:, :3]
        u, v, z = raw_pixels(pts_b)
        uv, zz = frame.camera.project(frame.laser_to_camera.apply(pts_l))
        np.testing.assert_allclose(uv[:, 0], H - 1 - v, atol=1e-6)
        np.testing.assert_allclose(uv[:, 1], u, atol=1e-6)
        np.testing.assert_allclose(zz, z, atol=1e-9)
        # gravity: body z (down) seen from the upright-mounted UTM-30LX
        np.testing.assert_allclose(frame.gravity, [0, 0, -1], atol=1e-12)
    # image and intrinsics rotate together: the laser's centre beam lands on the painted pixel
    first = store[0]
    uv, _ = first.camera.project(first.laser_to_camera.apply(first.scan.points(keep_invalid=True)[[540]]))
    col, row = np.rint(uv[0]).astype(int)
    np.testing.assert_array_equal(first.rgb[row, col], [255, 255, 255])
    assert (first.rgb.reshape(-1, 3) == 255).all(axis=1).sum() <= 3


def test_velodyne_frame_option_and_default_dates(tmp_path: Path) -> None:
    src = fx.write_nclt(tmp_path / "src", {"2012-01-08": 1})
    code, out = run(str(src), "--out", str(tmp_path / "n.h5"), "--velodyne-frame", "velodyne")
    assert code == 0, out
    assert "the 'body' frame fits better: consider --velodyne-frame body" in out
    absent = next(line for line in out.splitlines() if line.startswith("paper dates not found"))
    assert "2012-11-04" in absent and "2012-01-08" not in absent
    pts = fx.velodyne_sync_points()
    body = (fx.ssc_to_homo(X_BODY_VEL) @ np.c_[pts, np.ones(len(pts))].T).T[:, :3]
    frame = open_store(tmp_path / "n.h5")[0]
    np.testing.assert_allclose(frame.depth, expected_depth(body), atol=7e-4)


def test_hokuyo_4m_layout(tmp_path: Path) -> None:
    model = HOKUYOS["4m"]
    raw = np.full(726, 20400, dtype="<u2")  # 20400 * 0.005 - 100 = 2.0 m
    path = tmp_path / "hokuyo_4m.bin"
    path.write_bytes(fx.hokuyo_record(123, np.full(726, 2.0)) + fx.hokuyo_record(456, np.full(726, -100.0)))
    t, values = read_hokuyo(path, model)
    np.testing.assert_array_equal(t, [123, 456])
    np.testing.assert_array_equal(values[0], raw)
    scan = hokuyo_scan(values[0], model)
    assert len(scan) == 726
    assert np.degrees(scan.angle_min) == pytest.approx(-135.0)
    assert np.degrees(scan.angle_increment) == pytest.approx(360 / 1024)
    assert np.degrees(scan.angles[384]) == pytest.approx(0.0)  # step 384 looks straight ahead
    assert np.degrees(scan.angle_max) == pytest.approx(119.8828125)
    assert not scan.valid[:44].any() and scan.valid[44:].all()
    assert not hokuyo_scan(values[1], model).valid.any()


def test_hokuyo_4m_conversion_gravity(tmp_path: Path) -> None:
    src = fx.write_nclt(tmp_path / "src", {"2012-01-08": 1})
    ts = [int(p.stem) for p in (src / "2012-01-08" / "lb3" / "Cam5").glob("*.tiff")]
    (src / "2012-01-08" / "hokuyo_4m.bin").write_bytes(fx.hokuyo_record(ts[0] + 2000, np.full(726, 1.5)))
    code, out = run(str(src), "--out", str(tmp_path / "n.h5"), "--laser", "4m")
    assert code == 0, out
    frame = open_store(tmp_path / "n.h5")[0]
    assert len(frame.scan) == 726
    # pitched 40 deg down (ssc roll 180, pitch -40): gravity leans towards the laser's +x
    np.testing.assert_allclose(frame.gravity, [np.sin(np.radians(40)), 0, -np.cos(np.radians(40))], atol=1e-9)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("cut_hokuyo", "hokuyo_30m.bin: record 31 is cut short: 2160 of 2170 bytes"),
        ("empty_hokuyo", "hokuyo_30m.bin: Hokuyo log has no records"),
        ("cut_velodyne", ".bin: 803 bytes is not a multiple of 8 (<HHHBB records)"),
        ("no_cam_params", "cam_params: camera calibration (cam_params) folder not found"),
        ("no_velodyne_sync", "velodyne_sync: folder not found (extract DATE_vel.tar.gz)"),
        ("tiff_size", ".tiff: image is 154x200, the undistortion map and calibration are for 154x202 (HxW)"),
        ("foreign_k", "lies outside the 154x202 (HxW) image of U2D_Cam5_1616X1232.txt: calibration and map do not match"),
        ("cut_u2d", "U2D_Cam5_1616X1232.txt: expected 31108 lines 'row col v u' after the header"),
    ],
)
def test_one_line_errors(tmp_path: Path, damage: str, message: str) -> None:
    src = fx.write_nclt(tmp_path / "src", {"2012-01-08": 4})
    date = src / "2012-01-08"
    hokuyo = date / "hokuyo_30m.bin"
    if damage == "cut_hokuyo":
        hokuyo.write_bytes(hokuyo.read_bytes()[:-10])
    elif damage == "empty_hokuyo":
        hokuyo.write_bytes(b"")
    elif damage == "cut_velodyne":
        first = sorted((date / "velodyne_sync").glob("*.bin"))[0]
        first.write_bytes(first.read_bytes()[:803])
    elif damage == "no_cam_params":
        (src / "cam_params").rename(src / "params")
    elif damage == "no_velodyne_sync":
        (date / "velodyne_sync").rename(date / "velodyne")
    elif damage == "tiff_size":
        first = sorted((date / "lb3" / "Cam5").glob("*.tiff"))[0]
        cv2.imwrite(str(first), fx.noise_image(200, 154, seed=9))
    elif damage == "foreign_k":
        k = fx.NCLT_K  # the full-size K does not fit the small map
        (src / "cam_params" / "K_cam5.csv").write_text("\n".join(",".join(map(str, r)) for r in k))
    elif damage == "cut_u2d":
        u2d = src / "cam_params" / "U2D_Cam5_1616X1232.txt"
        u2d.write_text("\n".join(u2d.read_text().splitlines()[:-3]) + "\n")
    code, out = run(str(src), "--out", str(tmp_path / "n.h5"), "--dates", "2012-01-08")
    assert code == 1
    lines = out.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], out


def test_scan_without_return_is_skipped(tmp_path: Path) -> None:
    src = fx.write_nclt(tmp_path / "src", {"2012-01-08": 2})
    log = src / "2012-01-08" / "hokuyo_30m.bin"
    data = bytearray(log.read_bytes())
    rec = 8 + 2 * 1081
    data[4 * rec + 8 : 5 * rec] = bytes(2 * 1081)  # record 4 (image 0's): all raw 0 = no return
    log.write_bytes(bytes(data))
    code, out = run(str(src), "--out", str(tmp_path / "n.h5"), "--dates", "2012-01-08")
    assert code == 0, out
    assert "frames written: 1" in out and "1  2D scan has no valid return" in out


def test_date_without_split_is_refused(tmp_path: Path) -> None:
    src = fx.write_nclt(tmp_path / "src", {"2012-02-02": 1})
    code, out = run(str(src), "--out", str(tmp_path / "n.h5"), "--dates", "2012-02-02")
    assert code == 1 and "2012-02-02: date has no split" in out
    code, out = run(str(src), "--out", str(tmp_path / "n.h5"), "--dates", "2012-02-02",
                    "--split", "val=2012-02-02")
    assert code == 0, out
    assert open_store(tmp_path / "n.h5")[0].split == "val"


@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_rotation_is_an_optical_axis_rotation_plus_axis_swap(direction: str) -> None:
    cam = PinholeCamera(fx=50.0, fy=52.0, cx=90.3, cy=70.8, width=181, height=141)
    rot_cam, cam_to_rot = rotate_camera(cam, direction)
    assert (rot_cam.width, rot_cam.height) == (141, 181)
    pts = np.random.default_rng(0).uniform([-3, -3, 2], [3, 3, 9], (50, 3))
    uv, z = cam.project(pts)
    uv_r, z_r = rot_cam.project(cam_to_rot.apply(pts))
    if direction == "cw":  # (u, v) -> (H - 1 - v, u)
        want = np.c_[cam.height - 1 - uv[:, 1], uv[:, 0]]
    else:  # (u, v) -> (v, W - 1 - u)
        want = np.c_[uv[:, 1], cam.width - 1 - uv[:, 0]]
    np.testing.assert_allclose(uv_r, want, atol=1e-9)
    np.testing.assert_allclose(z_r, z)
    img = np.arange(141 * 181 * 3, dtype=np.uint32).reshape(141, 181, 3).astype(np.uint8)
    np.testing.assert_array_equal(rotate_image(img, direction), np.rot90(img, k=-1 if direction == "cw" else 1))


def test_upright_rotation_follows_gravity() -> None:
    assert upright_rotation(np.array([1.0, 0.01, 0.0])) == "cw"
    assert upright_rotation(np.array([-1.0, 0.01, 0.0])) == "ccw"
    assert upright_rotation(np.array([0.1, 0.99, 0.0])) == "none"


def test_u2d_map_reader(tmp_path: Path) -> None:
    path = tmp_path / "U2D_Cam5_1616X1232.txt"
    fx.write_u2d(path, (7, 5))
    map_u, map_v = read_u2d_map(path)
    assert map_u.shape == (5, 7)
    np.testing.assert_array_equal(map_u, np.arange(7)[None, :] + fx.U2D_SHIFT[0] + np.zeros((5, 1)))
    np.testing.assert_array_equal(map_v, np.arange(5)[:, None] + fx.U2D_SHIFT[1] + np.zeros((1, 7)))


def test_workers_write_the_same_store(tmp_path: Path) -> None:
    src = fx.write_nclt(tmp_path / "src", DATES, scan_gap_frame=1)
    cm.workers_agree(["convert", "nclt", str(src), "--dates", ",".join(DATES)], tmp_path / "n.h5")
