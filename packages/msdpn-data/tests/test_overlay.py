"""``msdpn-data overlay``: the scan drawn on the image, at pixels computed here by hand."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from click.testing import CliRunner
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform
from msdpn_data.cli import main
from msdpn_data.colour import COLOUR_MAPS
from msdpn_data.store import StoreWriter

W, H = 64, 48
CAM = PinholeCamera(fx=50.0, fy=50.0, cx=31.5, cy=23.5, width=W, height=H)
# laser x (forward) -> camera z, laser y (left) -> camera -x, laser z (up) -> camera -y; 0.1 m below
L2C = RigidTransform(np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]), [0.0, 0.1, 0.0])
ANGLES = np.linspace(-0.4, 0.4, 9)
RANGES = np.linspace(1.0, 5.0, 9)  # the rightmost beam (most negative angle) is nearest


def rgb() -> np.ndarray:
    v, u = np.mgrid[0:H, 0:W]
    return np.stack([u * 2, v * 3, np.full_like(u, 90)], -1).astype(np.uint8)


def write_store(path: Path) -> None:
    scan = LaserScan(np.r_[RANGES, 0.0].astype(np.float32), ANGLES[0], ANGLES[1] - ANGLES[0], 0.05, 30.0)
    with StoreWriter.open(path, dataset="t", depth_units="mm", depth_range=(0.1, 10.0), command="test",
                          options={}) as w:
        w.add_sequence("s", camera=CAM, laser_to_camera=L2C, provenance={})
        for i in range(2):
            w.add_frame("s", key=f"{i}", rgb=rgb(), depth=np.zeros((H, W), np.float32), scan=scan,
                        timestamp=float(i), split="test")


def hand_pixels() -> tuple[np.ndarray, np.ndarray]:
    """u = cx - fx tan(a); v = cy + fy * 0.1 / (r cos a), rounded to the nearest pixel."""
    u = np.rint(31.5 - 50.0 * np.tan(ANGLES)).astype(int)
    v = np.rint(23.5 + 50.0 * 0.1 / (RANGES * np.cos(ANGLES))).astype(int)
    return u, v


def test_overlay_draws_each_beam_where_it_projects(tmp_path: Path) -> None:
    store = tmp_path / "s.h5"
    write_store(store)
    out = tmp_path / "o.png"
    result = CliRunner().invoke(main, ["overlay", str(store), "--frame", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    u, v = hand_pixels()
    assert f"9 of 9 valid beams in the image, rows {v.min()}-{v.max()} of 48" in result.output
    assert "depth 0.92-4.61 m" in result.output  # r cos(a) of the nearest and farthest beams
    img = cv2.imread(str(out))
    assert img.shape == (H, W, 3)
    drawn = np.zeros((H, W), bool)
    drawn[v, u] = True
    np.testing.assert_array_equal(img[~drawn], rgb()[:, :, ::-1][~drawn])  # untouched elsewhere
    near, far = img[v[0], u[0]], img[v[-1], u[-1]]  # BGR
    turbo = COLOUR_MAPS["turbo"][:, ::-1]  # the default: the nearest beam is its first colour, the farthest its last
    np.testing.assert_array_equal(near, turbo[0])
    np.testing.assert_array_equal(far, turbo[-1])
    assert near[0] > near[2] and far[2] > 100 and far[2] > far[0] + 80  # dark blue, dark red
    assert (img[v, u] != rgb()[:, :, ::-1][v, u]).any(axis=1).all()
    assert "(turbo: near = dark blue, far = dark red)" in result.output
    # the paper's jet, reversed: near red, far blue
    result = CliRunner().invoke(main, ["overlay", str(store), "--frame", "1", "--out", str(out), "--colour-map", "jet"])
    assert result.exit_code == 0 and "(jet: near = red, far = blue)" in result.output, result.output
    img = cv2.imread(str(out))
    near, far = img[v[0], u[0]], img[v[-1], u[-1]]  # BGR
    assert near[2] > 100 and near[2] > near[0] + 80 and far[0] > 100 and far[0] > far[2] + 80


def test_overlay_radius_and_errors(tmp_path: Path) -> None:
    store = tmp_path / "s.h5"
    write_store(store)
    out = tmp_path / "big.png"
    result = CliRunner().invoke(main, ["overlay", str(store), "--frame", "0", "--out", str(out), "--radius", "3"])
    assert result.exit_code == 0, result.output
    img = cv2.imread(str(out)).astype(int)
    changed = (img != rgb()[:, :, ::-1]).any(axis=2)
    u, v = hand_pixels()
    for du, dv in [(0, 0), (2, 0), (0, -2), (1, 1)]:  # inside a disc of radius 3 (diameter 5)
        assert changed[v[4] + dv, u[4] + du]
    assert not changed[v[4] - 8 :, :].all() and not changed[0, 0]
    result = CliRunner().invoke(main, ["overlay", str(store), "--frame", "5"])
    assert result.exit_code == 1 and "frame 5 does not exist; the store has 2 frames" in result.output
    result = CliRunner().invoke(main, ["overlay", str(store), "--frame", "0", "--out", str(tmp_path / "o.jpg")])
    assert result.exit_code != 0 and "use a .png name" in result.output
