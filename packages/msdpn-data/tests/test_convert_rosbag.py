"""``msdpn-data convert rosbag``: real ROS 1, ROS 2 sqlite3 and mcap bags written with rosbags.

Each conversion is checked against the scene the bag was written from (msdpn_data.testing.bags): a wall
at a known distance, seen by the camera (depth) and by the laser (ranges), with the extrinsics of
the tf tree composed by hand with 4x4 matrices.
"""

from __future__ import annotations

import pickle
from contextlib import ExitStack
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_core.calibration import LaserSpec, Rig, write_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.projection import projected_depth
from msdpn_core.transform import RigidTransform
from msdpn_data.cli import main
from msdpn_data.converters import rosbag
from msdpn_data.ros import bag as rb
from msdpn_data.ros.bag import tf_chain
from msdpn_data.store import open_store
from msdpn_data.testing import bags as fr
from msdpn_test_helpers import compare as cm
from msdpn_test_helpers import resume as rc
from msdpn_test_helpers.real import real_hokuyo_bags


def convert(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, ["convert", "rosbag", *args, "--no-progress"])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.output


def bag(tmp_path: Path, **kw: object) -> Path:
    scene = kw.pop("scene", None) or fr.Scene()
    spec = fr.BagSpec(scene=scene, **kw)  # type: ignore[arg-type]
    return fr.write_bag(tmp_path / fr.bag_name(spec.fmt), spec)


def hand_projection(scene: fr.Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every valid beam through the tf chain and K, by hand: beam numbers, u, v (rounded), z."""
    r = scene.wall_ranges()
    a = scene.angle_min + np.arange(scene.beams) * scene.angle_increment
    pts = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a), np.ones_like(a)])
    pc = (fr.laser_to_optical() @ pts)[:3]
    uvw = scene.K @ pc
    u, v = np.rint(uvw[0] / uvw[2]), np.rint(uvw[1] / uvw[2])
    ok = (r > 0) & (pc[2] > 0) & (u >= 0) & (u < scene.width) & (v >= 0) & (v < scene.height)
    return np.flatnonzero(ok), u[ok].astype(int), v[ok].astype(int), pc[2][ok]


CASES = [("ros1", "rgb8", "16UC1"), ("sqlite3", "bgr8", "32FC1"), ("mcap", "mono8", "16UC1"),
         ("ros1", "png", "32FC1"), ("mcap", "jpeg", "16UC1"), ("sqlite3", "png", "compressedDepth"),
         ("mcap-file", "rgb8", "16UC1")]


@pytest.mark.parametrize(("fmt", "color", "depth"), CASES, ids=["-".join(c) for c in CASES])
def test_conversion_matches_the_scene(tmp_path: Path, fmt: str, color: str, depth: str) -> None:
    scene = fr.Scene(frames=6, drop_scans_near=(2,), drop_depth=(4,))
    src = bag(tmp_path, fmt=fmt, color=color, depth=depth, scene=scene)
    out = tmp_path / "bag.h5"
    code, text = convert(str(src), "--out", str(out), "--preset", "realsense-hokuyo")
    assert code == 0, text
    assert "frames written: 4" in text
    assert "1  no depth image within 12.5 ms" in text and "1  no scan within 12.5 ms" in text
    assert "image-to-scan offset median 3.00 ms" in text
    store = open_store(out)
    assert [int(f.key) for f in store] == [int(round(t * 1e9)) for t in np.delete(scene.image_times(), [2, 4])]
    wall = scene.wall_ranges()
    gt = scene.wall_depth()
    beams, u, v, z = hand_projection(scene)
    assert len(beams) > 30
    for f in store:
        i = int(np.argmin(np.abs(scene.image_times() - f.timestamp)))
        assert f.timestamp == pytest.approx(scene.image_times()[i], abs=1e-6)
        assert f.sequence == src.stem and f.split == "train"
        # intrinsics from CameraInfo, extrinsics = the tf chain, gravity = base_link's -z
        np.testing.assert_allclose(f.camera.K, scene.K, atol=1e-12)
        assert f.camera.size == (scene.height, scene.width)
        np.testing.assert_allclose(f.laser_to_camera.matrix, fr.laser_to_optical(), atol=1e-9)
        np.testing.assert_allclose(f.gravity, fr.base_to("laser")[:3, :3].T @ [0, 0, -1], atol=1e-9)
        # the colour image, decoded per encoding
        want = scene.rgb(i)
        if color == "mono8":
            want = np.repeat(want[:, :, :1], 3, axis=2)
        if color == "jpeg":
            assert np.abs(f.rgb.astype(int) - want).mean() < 12
        else:
            np.testing.assert_array_equal(f.rgb, want)
        # depth: millimetres as written (16UC1) or metres to the millimetre (32FC1)
        np.testing.assert_allclose(f.depth, np.rint(gt * 1000) / 1000, atol=1e-6)
        # the scan as recorded; 0 is a Hokuyo's no-return
        assert len(f.scan) == scene.beams
        assert f.scan.angle_min == pytest.approx(scene.angle_min)
        np.testing.assert_array_equal(f.scan.ranges, wall)
        np.testing.assert_array_equal(f.scan.valid, wall > 0)
        # proj-d from the stored calibration lands where the hand projection says ...
        pd = projected_depth(f.scan, f.camera, f.laser_to_camera)
        zbuf = np.full(pd.shape, np.inf)
        np.minimum.at(zbuf, (v, u), z)
        want_pd = np.where(np.isfinite(zbuf), zbuf, 0).astype(np.float32)
        np.testing.assert_allclose(pd, want_pd, atol=1e-5)
        # ... and on the wall the depth image shows (the wall's depth gradient is < 3 mm/px)
        np.testing.assert_allclose(f.depth[v, u], z, atol=0.004)


def test_tf_chain_composes_both_ways() -> None:
    edges = [(p, c, RigidTransform.from_matrix(fr.homogeneous(t, q))) for p, c, t, q in fr.TF_EDGES]
    t = tf_chain(edges, "laser", "camera_color_optical_frame", "test")
    np.testing.assert_allclose(t.matrix, fr.laser_to_optical(), atol=1e-12)
    back = tf_chain(edges, "camera_color_optical_frame", "laser", "test")
    np.testing.assert_allclose(back.matrix, np.linalg.inv(fr.laser_to_optical()), atol=1e-12)


def test_rig_file_replaces_camera_info_and_tf(tmp_path: Path) -> None:
    scene = fr.Scene(frames=3)
    src = bag(tmp_path, fmt="mcap", camera_info=False, tf_static=False, scene=scene)
    rig_path = tmp_path / "rig.yaml"
    l2c = RigidTransform.from_matrix(fr.laser_to_optical())
    cam = PinholeCamera(fx=40.0, fy=41.0, cx=30.0, cy=22.0, width=scene.width, height=scene.height)
    laser = LaserSpec(scene.angle_min, scene.angle_increment, scene.beams, 0.02, 20.0, "Hokuyo UST-20LX")
    write_rig(rig_path, Rig(cam, l2c, laser, gravity=np.array([0.0, 0.1, -1.0])))
    code, text = convert(str(src), "--out", str(tmp_path / "r.h5"), "--preset", "kaist")
    assert code == 1 and "no camera intrinsics" in text and "--rig" in text
    code, text = convert(str(src), "--out", str(tmp_path / "r.h5"), "--preset", "kaist", "--rig", str(rig_path),
                         "--split", "test")
    assert code == 0, text
    f = open_store(tmp_path / "r.h5")[0]
    np.testing.assert_allclose(f.camera.K, cam.K)
    np.testing.assert_allclose(f.laser_to_camera.matrix, l2c.matrix, atol=1e-12)
    np.testing.assert_allclose(f.gravity, np.array([0.0, 0.1, -1.0]) / np.linalg.norm([0.0, 0.1, -1.0]))
    assert f.split == "test"
    # a rig for another camera size, or another laser, is refused
    write_rig(rig_path, Rig(PinholeCamera(40, 40, 30, 22, 80, 60), l2c, laser))
    code, text = convert(str(src), "--out", str(tmp_path / "x.h5"), "--preset", "kaist", "--rig", str(rig_path))
    assert code == 1 and f"camera is 60x80 but /camera/color/image_raw images in {src.name} are 48x64 (HxW)" in text
    write_rig(rig_path, Rig(cam, l2c, LaserSpec(0.0, 0.01, 100, 0.02, 20.0)))
    code, text = convert(str(src), "--out", str(tmp_path / "x.h5"), "--preset", "kaist", "--rig", str(rig_path))
    assert code == 1 and "laser has 100 beams" in text and "have 271" in text


def test_topics_by_flag_frames_and_notes(tmp_path: Path) -> None:
    src = bag(tmp_path, fmt="sqlite3", depth=None, distortion=(0.1, -0.05, 0.0, 0.0, 0.0))
    out = tmp_path / "t.h5"
    # without --image-topic nor a preset there is one Image topic: it is the colour one
    code, text = convert(str(src), "--out", str(out), "--camera-frame", "camera_link")
    assert code == 0, text
    assert "no depth topic" in text and "plumb_bob distortion" in text
    assert "is 'camera_link' the optical frame" in text
    f = open_store(out)[0]
    assert not f.depth.any()
    want = np.linalg.inv(fr.base_to("camera_link")) @ fr.base_to("laser")
    np.testing.assert_allclose(f.laser_to_camera.matrix, want, atol=1e-9)
    code, text = convert(str(src), "--out", str(tmp_path / "y.h5"), "--image-topic", "/camera/depth",
                         "--scan-topic", "/scan")
    assert code == 1 and "topic /camera/depth is not in the bag (--image-topic)" in text
    assert "/camera/color/image_raw" in text
    code, text = convert(str(src), "--out", str(tmp_path / "y.h5"), "--laser-frame", "hokuyo")
    assert code == 1 and "frame 'hokuyo' is not in /tf_static" in text and "laser" in text


def test_clear_errors(tmp_path: Path) -> None:
    out = str(tmp_path / "e.h5")
    code, text = convert(str(tmp_path / "none.bag"), "--out", out)
    assert code == 1 and text.strip().endswith("none.bag: bag not found")
    good = bag(tmp_path).read_bytes()
    # a truncated bag (its index is at the end)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(good[: len(good) * 2 // 3])
    code, text = convert(str(cut), "--out", out, "--preset", "kaist")
    assert code == 1 and "cut.bag: the bag's index is missing or cut short" in text and "rosbag reindex" in text
    assert len(text.strip().splitlines()) == 1
    # #ROSRECORD V1.2: rosbags rejects the file magic
    old = tmp_path / "old.bag"
    old.write_bytes(b"#ROSRECORD V1.2\n" + good[len(b"#ROSBAG V2.0\n"):])
    code, text = convert(str(old), "--out", out, "--preset", "kaist")
    assert code == 1 and "bag format V1.2" in text and "rosbag filter BAG NEW.bag True" in text
    # an index record rosbags only asserts on (as with some early V2.0 bags)
    early = tmp_path / "early.bag"
    i = good.index(b"\x04\x00\x00\x00op=\x04")
    early.write_bytes(good[:i] + b"\x04\x00\x00\x00op=\x09" + good[i + 8:])
    code, text = convert(str(early), "--out", out, "--preset", "kaist")
    assert code == 1 and "early V2.0 index layout" in text and "rosbag reindex" in text
    # a truncated ROS 2 storage file
    for fmt in ("mcap", "sqlite3"):
        src = bag(tmp_path, fmt=fmt)
        f = next(p for p in src.iterdir() if p.suffix in (".mcap", ".db3"))
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
        code, text = convert(str(src), "--out", out, "--preset", "kaist")
        assert code == 1 and "cut short or damaged" in text, text
    # a bare .mcap file cut short
    src = bag(tmp_path, fmt="mcap-file")
    src.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    code, text = convert(str(src), "--out", out, "--preset", "kaist")
    assert code == 1 and "robot.mcap: a storage file of the bag is cut short or damaged" in text, text


def test_an_empty_bag_says_it_holds_no_messages(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer

    with Writer(tmp_path / "empty.bag"):
        pass  # a recording that was started and stopped with nothing published
    code, text = convert(str(tmp_path / "empty.bag"), "--out", str(tmp_path / "e.h5"))
    assert code == 1 and "empty.bag: the bag holds no messages" in text, text
    assert "--image-topic" not in text and len(text.strip().splitlines()) == 1
    # a ROS 2 recording whose topics were subscribed but never published on: topics, no messages
    for fmt in ("mcap", "mcap-file"):
        empty = fr.write_messages(tmp_path / f"e-{fr.bag_name(fmt)}", fmt, [])
        code, text = convert(str(empty), "--out", str(tmp_path / "e.h5"))
        assert code == 1 and "the bag holds no messages" in text, text
    assert not (tmp_path / "e.h5").exists()


def test_calibration_and_scan_errors(tmp_path: Path) -> None:
    out = str(tmp_path / "e.h5")
    (tmp_path / "a").mkdir()
    src = bag(tmp_path / "a", info_size=(80, 60))
    code, text = convert(str(src), "--out", out, "--preset", "kaist")
    assert code == 1 and ("[/camera/color/camera_info]: camera is 60x80 but /camera/color/image_raw images are "
                          "48x64 (HxW)") in text
    (tmp_path / "b").mkdir()
    src = bag(tmp_path / "b", fmt="mcap", empty_scans=True)
    code, text = convert(str(src), "--out", out, "--preset", "kaist")
    assert code == 1 and "[/scan]: no scan with any beam" in text
    (tmp_path / "c").mkdir()
    src = bag(tmp_path / "c", tf_static=False)
    code, text = convert(str(src), "--out", out, "--preset", "kaist")
    assert code == 1 and "no /tf_static messages: give --rig" in text


def test_sigkill_then_resume_equals_clean_run(tmp_path: Path) -> None:
    scene = fr.Scene(frames=40, drop_scans_near=(5,))
    src = bag(tmp_path, fmt="ros1", color="png", scene=scene)
    out = tmp_path / "killed.h5"
    text = rc.sigkill_then_resume(["convert", "rosbag", str(src), "--out", str(out), "--preset", "kaist"],
                                  out, total=39)
    assert "1  no scan within 12.5 ms" in text
    clean = tmp_path / "clean.h5"
    code, text = convert(str(src), "--out", str(clean), "--preset", "kaist")
    assert code == 0, text
    a, b = rc.frames_of(out), rc.frames_of(clean)
    assert sorted(a) == sorted(b) and len(a) == 39
    for key in a:
        for x, y in zip(a[key], b[key], strict=True):
            np.testing.assert_array_equal(x, y)


def test_recording_delay_header_and_bag_clocks(tmp_path: Path) -> None:
    """Depth recorded 0.33 s late, scans 0.06 s early: header stamps still match (the frames read
    ahead and buffer), bag times do not: no image pairs, which is an error naming the clocks'
    offset (and no store), and a wide tolerance pairs the wrong depth images."""
    scene = fr.Scene(frames=8)
    src = bag(tmp_path, fmt="mcap", latency={fr.DEPTH_TOPIC: 0.33, fr.SCAN_TOPIC: -0.06}, scene=scene)
    out = tmp_path / "h.h5"
    code, text = convert(str(src), "--out", str(out), "--preset", "kaist")
    assert code == 0 and "frames written: 8" in text, text
    for f in open_store(out):
        np.testing.assert_allclose(f.depth, np.rint(scene.wall_depth() * 1000) / 1000, atol=1e-6)
        np.testing.assert_array_equal(f.scan.ranges, scene.wall_ranges())
    code, text = convert(str(src), "--out", str(tmp_path / "b.h5"), "--preset", "kaist", "--clock", "bag")
    assert code == 1 and len(text.strip().splitlines()) == 1, text
    assert (f"none of the 8 images of {fr.COLOR_TOPIC} has a depth image of {fr.DEPTH_TOPIC} within 12.5 ms on "
            f"the bag's record times") in text
    assert (f"header stamps trail the bag's record times by 0.334 s on {fr.DEPTH_TOPIC} and trail them by "
            f"0.004 s on {fr.COLOR_TOPIC}; use --clock header (8 of 8 images pair on its times)") in text
    assert not (tmp_path / "b.h5").exists() and not list(tmp_path.glob("b.h5*"))
    code, text = convert(str(src), "--out", str(tmp_path / "c.h5"), "--preset", "kaist", "--clock", "bag",
                         "--depth-tolerance-ms", "40")
    assert code == 0 and "frames written: 5" in text and "3  no depth image within 40 ms" in text, text
    assert "image-to-depth offset median 30.00 ms" in text


def test_several_bags_are_sequences(tmp_path: Path) -> None:
    a = bag(tmp_path, fmt="ros1", scene=fr.Scene(frames=2))
    b = bag(tmp_path, fmt="sqlite3", scene=fr.Scene(frames=3, t0=1_700_000_000.0))
    db3 = next(b.glob("*.db3"))  # the storage file inside a ROS 2 bag stands for its folder
    out = tmp_path / "two.zarr"
    code, text = convert(str(a), str(db3), "--out", str(out), "--preset", "kaist")
    assert code == 0 and "frames written: 5" in text, text
    store = open_store(out)
    assert {k: len(store.indices(sequence=k)) for k in store.sequences} == {"robot": 2, "robot_sqlite3": 3}
    (tmp_path / "other").mkdir()
    again = bag(tmp_path / "other", fmt="ros1")
    code, text = convert(str(a), str(again), "--out", str(tmp_path / "dup.h5"), "--preset", "kaist")
    assert code == 1 and "two bags give the same sequence name" in text


def test_ros2_bag_without_message_definitions(tmp_path: Path) -> None:
    """sqlite3 bags of ROS 2 before Iron carry no type definitions: the default types read them."""
    import sqlite3

    scene = fr.Scene(frames=3)
    src = bag(tmp_path, fmt="sqlite3", color="bgr8", scene=scene)
    with sqlite3.connect(next(src.glob("*.db3"))) as db:
        db.execute("DELETE FROM message_definitions")
    code, text = convert(str(src), "--out", str(tmp_path / "o.h5"), "--preset", "kaist")
    assert code == 0 and "frames written: 3" in text, text
    f = open_store(tmp_path / "o.h5")[1]
    np.testing.assert_array_equal(f.rgb, scene.rgb(1))
    np.testing.assert_allclose(f.laser_to_camera.matrix, fr.laser_to_optical(), atol=1e-9)


def test_info_shows_where_the_scan_lands(tmp_path: Path) -> None:
    scene = fr.Scene(frames=3)
    src = bag(tmp_path, fmt="mcap", scene=scene)
    out = tmp_path / "i.h5"
    assert convert(str(src), "--out", str(out), "--preset", "kaist")[0] == 0
    _, u, v, _ = hand_projection(scene)
    pixels = np.unique(v * scene.width + u).size  # beams sharing a pixel count once (z-buffer)
    result = CliRunner().invoke(main, ["info", str(out)])
    assert result.exit_code == 0, result.output
    line = next(ln for ln in result.output.splitlines() if ln.strip().startswith("at the stored size"))
    assert f"min v {v.min():.1f} ± 0.0 px" in line and f"{pixels:.1f} beams in the image per frame" in line


def test_workers_write_the_same_store(tmp_path: Path) -> None:
    bags = []
    for k, fmt in enumerate(("ros1", "mcap")):
        spec = fr.BagSpec(scene=fr.Scene(frames=4, drop_scans_near=(k,)), fmt=fmt)
        bags.append(str(fr.write_bag(tmp_path / f"{k}-{fr.bag_name(fmt)}", spec)))
    cm.workers_agree(["convert", "rosbag", *bags, "--preset", "kaist"], tmp_path / "r.h5")


def test_a_worker_opens_the_bag_without_indexing_it_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the index pass deserializes every image: a worker gets its result, pickled, instead
    spec = fr.BagSpec(scene=fr.Scene(frames=4, drop_scans_near=(1,)), fmt="mcap")
    path = fr.write_bag(tmp_path / fr.bag_name("mcap"), spec)
    with ExitStack() as stack:
        [job], _ = rosbag.rosbag_jobs([path], rb.RosbagOptions().with_preset("kaist"), stack)
        want = [(f.key, f.skip_reason, None if f.load is None else f.load()) for f in job.frames]
    reopen = pickle.loads(pickle.dumps(job.reopen))
    monkeypatch.setattr(rb, "index_bag", lambda *a: pytest.fail("indexed the bag again"))
    with ExitStack() as stack:
        again = reopen(stack)
        got = [(f.key, f.skip_reason, None if f.load is None else f.load()) for f in again.frames]
    assert [w[:2] for w in want] == [g[:2] for g in got] and any(w[1] for w in want)
    for w, g in zip(want, got, strict=True):
        if w[2] is not None:
            for name in ("rgb", "depth"):
                np.testing.assert_array_equal(getattr(w[2], name), getattr(g[2], name))
            np.testing.assert_array_equal(w[2].scan.ranges, g[2].scan.ranges)
    assert (again.camera, again.provenance) == (job.camera, job.provenance)


REAL_BAGS = real_hokuyo_bags()


@pytest.mark.parametrize("real", REAL_BAGS)
def test_a_real_hokuyos_scans_convert_as_recorded(tmp_path: Path, real: Path) -> None:
    # a real recording's scans, byte for byte, each paired with an image 3 ms after it
    scene = fr.Scene()
    scans = fr.bag_around_real_scans(tmp_path / "real.bag", real, scene)
    first = scans[0]
    rig_path = tmp_path / "rig.yaml"
    cam = PinholeCamera(fx=40.0, fy=41.0, cx=31.5, cy=24.0, width=scene.width, height=scene.height)
    laser = LaserSpec(first.angle_min, first.angle_increment, len(first.ranges), first.range_min, first.range_max)
    write_rig(rig_path, Rig(cam, RigidTransform.from_matrix(fr.laser_to_optical()), laser))
    out = tmp_path / "real.h5"
    code, text = convert(str(tmp_path / "real.bag"), "--out", str(out), "--rig", str(rig_path),
                         "--scan-topic", "right_scan")  # the recorder's topic has no leading slash
    assert code == 0, text
    ranges = np.stack([np.asarray(s.ranges, np.float32) for s in scans])
    assert (ranges == 0).any() and np.isinf(ranges).any()  # both of the recording's no-return values
    valid = (np.isfinite(ranges) & (ranges >= first.range_min) & (ranges < first.range_max)).sum(1)
    assert f"frames written: {len(scans)}" in text and "frames skipped: 0" in text
    assert f"valid beams per scan {valid.min()} / {np.median(valid):g} / {valid.max()}" in text
    store = open_store(out)
    for i, frame in enumerate(store):  # stored as recorded: no-returns kept, read as invalid
        np.testing.assert_array_equal(frame.scan.ranges, ranges[i])
        assert int(frame.scan.valid.sum()) == valid[i]
        stamp = scans[i].header.stamp
        assert frame.timestamp == pytest.approx(stamp.sec + stamp.nanosec * 1e-9 + 0.003, abs=1e-6)
    store.close()
    # two conversion workers, each opening its bag from the main process's plan, write the same
    # store as one process (the second bag: the same scans, images 5 ms after them)
    fr.bag_around_real_scans(tmp_path / "later.bag", real, scene, offset=0.005)
    cm.workers_agree(["convert", "rosbag", str(tmp_path / "real.bag"), str(tmp_path / "later.bag"),
                      "--rig", str(rig_path), "--scan-topic", "right_scan"], tmp_path / "workers.h5")
