"""``msdpn-data convert kaist``: the documented folder layout, written here file by file.

The scene is the rosbag fixtures' wall (msdpn_data.testing.bags): known depth, known ranges, and a rig
whose extrinsics are the tf chain composed by hand.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_core.calibration import LaserSpec, Rig, write_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.projection import project_scan
from msdpn_core.transform import RigidTransform
from msdpn_data.cli import main
from msdpn_data.store import open_store
from msdpn_data.testing import bags as fr
from msdpn_test_helpers import compare as cm
from msdpn_test_helpers import resume as rc

SCENE = fr.Scene(frames=5)


def rig(scene: fr.Scene = SCENE, width: int | None = None) -> Rig:
    cam = PinholeCamera.from_matrix(scene.K, width or scene.width, scene.height)
    laser = LaserSpec(scene.angle_min, scene.angle_increment, scene.beams, 0.02, 20.0, "Hokuyo UST-20LX")
    return Rig(cam, RigidTransform.from_matrix(fr.laser_to_optical()), laser, gravity=np.array([0.0, 0.0, -1.0]))


def write_scene(folder: Path, scene: fr.Scene = SCENE, *, scans: str = "csv", missing_depth: tuple[int, ...] = (),
                scan_gap: tuple[int, ...] = ()) -> None:
    """rgb/, depth/, timestamps.csv and scans.{csv,npy} of one scene."""
    (folder / "rgb").mkdir(parents=True)
    (folder / "depth").mkdir()
    times = scene.image_times()
    lines = ["name,timestamp"]
    for i, t in enumerate(times):
        name = f"{i:06d}"
        cv2.imwrite(str(folder / "rgb" / f"{name}.png"), scene.rgb(i)[:, :, ::-1])
        if i not in missing_depth:
            cv2.imwrite(str(folder / "depth" / f"{name}.png"), np.rint(scene.wall_depth() * 1000).astype(np.uint16))
        lines.append(f"{name},{t:.6f}")
    (folder / "timestamps.csv").write_text("\n".join(lines) + "\n")
    st = scene.scan_times()
    for i in scan_gap:
        st = st[np.abs(st - times[i]) > 0.0126]
    table = np.c_[st, np.tile(scene.wall_ranges(), (st.size, 1))]
    if scans == "npy":
        np.save(folder / "scans.npy", table)
    else:
        rows = [",".join([f"{r[0]:.6f}"] + [f"{x:.6f}" for x in r[1:]]) for r in table]
        (folder / "scans.csv").write_text("# timestamp,ranges...\n" + "\n".join(rows) + "\n")


def write_source(root: Path) -> Path:
    root.mkdir(parents=True)
    write_rig(root / "rig.yaml", rig())
    write_scene(root / "train" / "lab-01", scans="csv", missing_depth=(3,))
    write_scene(root / "office-02", scans="npy", scan_gap=(1,))
    (root / "splits.txt").write_text("# scene split\noffice-02 test\n")
    return root


def convert(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, ["convert", "kaist", *args, "--no-progress"])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.output


def test_conversion_matches_the_scene(tmp_path: Path) -> None:
    src = write_source(tmp_path / "src")
    out = tmp_path / "k.zarr"
    code, text = convert(str(src), "--out", str(out))
    assert code == 0, text
    assert "frames written: 8" in text and "1  no depth image" in text and "1  no scan within 12.5 ms" in text
    store = open_store(out)
    assert sorted(store.sequences) == ["lab-01", "office-02"]
    assert {f.sequence: f.split for f in store} == {"lab-01": "train", "office-02": "test"}
    assert [f.key for f in store if f.sequence == "lab-01"] == ["000000", "000001", "000002", "000004"]
    wall = SCENE.wall_ranges()
    for f in store:
        i = int(f.key)
        assert f.timestamp == pytest.approx(SCENE.image_times()[i], abs=1e-6)
        np.testing.assert_array_equal(f.rgb, SCENE.rgb(i))
        np.testing.assert_allclose(f.depth, np.rint(SCENE.wall_depth() * 1000) / 1000, atol=1e-6)
        np.testing.assert_allclose(f.scan.ranges, wall, atol=1e-6)
        np.testing.assert_allclose(f.laser_to_camera.matrix, fr.laser_to_optical(), atol=1e-9)
        np.testing.assert_allclose(f.camera.K, SCENE.K, atol=1e-12)
        # the scan lands on the wall the depth image shows: its projected depth equals the GT there
        hits = project_scan(f.scan, f.camera, f.laser_to_camera)
        assert len(hits) > 30
        np.testing.assert_allclose(f.depth[hits.v, hits.u], hits.depth, atol=0.004)
    # --split overrides splits.txt and folders
    code, text = convert(str(src), "--out", str(tmp_path / "s.h5"), "--split", "val=office-*", "--scenes", "office-02")
    assert code == 0, text
    assert {f.split for f in open_store(tmp_path / "s.h5")} == {"val"}


def test_per_scene_rig_and_clear_errors(tmp_path: Path) -> None:
    src = write_source(tmp_path / "src")
    out = str(tmp_path / "e.h5")
    office = src / "office-02"
    # a calibration for another image size
    write_rig(office / "rig.yaml", rig(width=80))
    code, text = convert(str(src), "--out", out)
    assert code == 1 and "office-02/rig.yaml [camera]: camera is 48x80 but" in text and "is 48x64 (HxW)" in text
    (office / "rig.yaml").unlink()
    # a truncated .npy
    data = (office / "scans.npy").read_bytes()
    (office / "scans.npy").write_bytes(data[: len(data) // 2])
    code, text = convert(str(src), "--out", out)
    assert code == 1 and "scans.npy: not a complete .npy array" in text
    # no scan at all
    np.save(office / "scans.npy", np.zeros((0, SCENE.beams + 1)))
    code, text = convert(str(src), "--out", out)
    assert code == 1 and "scans.npy: holds no scan" in text
    (office / "scans.npy").unlink()
    # a truncated csv (the last row cut short)
    lab = src / "train" / "lab-01"
    text_csv = (lab / "scans.csv").read_text()
    (lab / "scans.csv").write_text(text_csv[: len(text_csv) - 400])
    code, text = convert(str(src), "--out", out, "--scenes", "lab-01")
    assert code == 1 and "scans.csv: row" in text and "the file is cut short" in text
    # a missing file
    code, text = convert(str(src), "--out", out, "--scenes", "office-02")
    assert code == 1 and "office-02/scans.csv: scans not found (scans.csv or scans.npy)" in text
    (lab / "timestamps.csv").unlink()
    code, text = convert(str(src), "--out", out, "--scenes", "lab-01")
    assert code == 1 and "lab-01/timestamps.csv: timestamps.csv not found" in text
    # a scene without a split
    write_scene(src / "hall-03")
    code, text = convert(str(src), "--out", out, "--scenes", "hall-03")
    assert code == 1 and "hall-03: scene has no split" in text


def test_sigkill_then_resume_equals_clean_run(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    scene = fr.Scene(frames=40)
    write_rig(src / "rig.yaml", rig(scene))
    write_scene(src / "test" / "long", scene, scans="npy")
    out = tmp_path / "killed.h5"
    rc.sigkill_then_resume(["convert", "kaist", str(src), "--out", str(out)], out, total=40)
    clean = tmp_path / "clean.h5"
    code, text = convert(str(src), "--out", str(clean))
    assert code == 0, text
    a, b = rc.frames_of(out), rc.frames_of(clean)
    assert sorted(a) == sorted(b) and len(a) == 40
    for key in a:
        for x, y in zip(a[key], b[key], strict=True):
            np.testing.assert_array_equal(x, y)


def test_workers_write_the_same_store(tmp_path: Path) -> None:
    src = write_source(tmp_path / "src")
    cm.workers_agree(["convert", "kaist", str(src)], tmp_path / "k.zarr")
