"""msdpn-bench predict on many frames: a recording in each of its four forms (ROS 1 bag, ROS 2
sqlite3 and MCAP folders, a bare .mcap) gives a depth stream that rosbags reads back, frame for
frame equal to single-frame predict on the same frames; ROS 1 bag and folder outputs; store
ranges and splits; the ONNX backend; one-line errors; SIGINT and SIGTERM finish the MCAP.

The recordings are real bags written with rosbags (msdpn_data.testing.bags): the converter's
scene, and the real Hokuyo scans (the committed excerpt, and the shared 243-scan recording
where it is present) paired with camera images, as the converter's tests pair them.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.pictures import BAR_WIDTH, GAP, TITLE_HEIGHT
from msdpn_bench.predict.outputs import depth_to_png16
from msdpn_core.calibration import LaserSpec, Rig, write_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.transform import RigidTransform
from msdpn_data.cli import main as data_main
from msdpn_data.testing import bags as fr
from msdpn_test_helpers.real import shared_data_dir
from rosbags.highlevel import AnyReader

pytestmark = pytest.mark.usefixtures("one_thread")

FORMS = ("ros1", "sqlite3", "mcap", "mcap-file")
#: 80x60 images: the checkpoint renders at 48x64, so every frame is resized and K follows.
SCENE = fr.Scene(width=80, height=60, frames=6, drop_scans_near=(2,))
OPTICAL = "camera_color_optical_frame"
REAL_EXCERPT = Path(__file__).resolve().parents[2] / "msdpn-data" / "tests" / "data" / fr.HOKUYO_EXCERPT
_SHARED = shared_data_dir(Path(__file__))


def invoke(cli, *args: str):  # noqa: ANN001, ANN201
    result = CliRunner().invoke(cli, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def read_bag(path: Path) -> dict[str, list]:
    """Every message of a bag or MCAP, deserialised by rosbags, by topic, in order."""
    topics: dict[str, list] = {}
    with AnyReader([path]) as reader:
        for conn, t, raw in reader.messages():
            topics.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype), conn.msgtype))
    return topics


def stamp_ns(msg) -> int:  # noqa: ANN001
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def depth_of(msg) -> np.ndarray:  # noqa: ANN001
    assert msg.encoding == "32FC1" and msg.is_bigendian == 0 and msg.step == msg.width * 4
    return np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), "<f4").reshape(msg.height, msg.width)


def single_frame_depths(checkpoint: Path, bag: Path, tmp: Path, *args: str, every: int = 1) -> dict[int, tuple]:
    """What single-frame predict gives for the recording's frames: the bag converted by
    msdpn-data convert rosbag (the same topics, pairing and rig), then ``predict --store
    --frame`` on every ``every``-th frame. Returns store frame -> (depth, prediction.json)."""
    store = tmp / "converted.h5"
    res = invoke(data_main, "convert", "rosbag", str(bag), "--out", str(store), "--no-progress", *args)
    assert res.exit_code == 0, res.output
    from msdpn_data.store import open_store

    n = len(open_store(store))
    out = {}
    for k in range(0, n, every):
        res = invoke(main, "predict", "--checkpoint", str(checkpoint), "--store", str(store), "--frame", str(k),
                     "--out", str(tmp / f"single-{k}"))
        assert res.exit_code == 0, res.output
        out[k] = (np.load(tmp / f"single-{k}" / "depth_m.npy"),
                  json.loads((tmp / f"single-{k}" / "prediction.json").read_text()))
    return out


@pytest.mark.parametrize("fmt", FORMS)
def test_each_recording_form_gives_single_frame_depth(checkpoint: Path, tmp_path: Path, fmt: str) -> None:
    bag = fr.write_bag(tmp_path / fr.bag_name(fmt), fr.BagSpec(fmt=fmt, depth=None, scene=SCENE))
    out = tmp_path / "depth.mcap"
    # one Image, one LaserScan and one CameraInfo topic: auto-detected; the rig from /tf_static + K
    res = invoke(main, "predict", "--checkpoint", str(checkpoint), "--bag", str(bag), "--out", str(out),
                 "--no-progress")
    assert res.exit_code == 0, res.output
    assert "wrote 5 frames" in res.stdout and "skipped 1 (1 no scan within 12.5 ms)" in res.stdout
    assert not (tmp_path / "depth.mcap.partial").exists()
    reference = single_frame_depths(checkpoint, bag, tmp_path)
    assert len(reference) == 5

    topics = read_bag(out)
    assert set(topics) == {"/msdpn/depth", "/msdpn/camera_info", "/msdpn/preview", fr.COLOR_TOPIC, fr.SCAN_TOPIC}
    assert {t: m[0][2] for t, m in topics.items()} == {
        "/msdpn/depth": "sensor_msgs/msg/Image", "/msdpn/camera_info": "sensor_msgs/msg/CameraInfo",
        "/msdpn/preview": "sensor_msgs/msg/CompressedImage", fr.COLOR_TOPIC: "sensor_msgs/msg/Image",
        fr.SCAN_TOPIC: "sensor_msgs/msg/LaserScan"}
    image_ns = [int(round(t * 1e9)) for t in np.delete(SCENE.image_times(), 2)]
    for k, ((t, depth, _), (_, info, _), (_, prev, _), (_, image, _), (_, scan, _)) in enumerate(zip(
            *(topics[n] for n in ("/msdpn/depth", "/msdpn/camera_info", "/msdpn/preview", fr.COLOR_TOPIC,
                                  fr.SCAN_TOPIC)), strict=True)):
        want, meta = reference[k]
        got = depth_of(depth)
        assert got.shape == (60, 80) and np.array_equal(got, want), k  # bit for bit, at the camera's size
        for msg in (depth, info, prev, image):  # the source image's stamp and frame
            assert stamp_ns(msg) == image_ns[k] and msg.header.frame_id == OPTICAL
        assert t == image_ns[k]
        cam = meta["camera"]
        assert (info.width, info.height) == (80, 60) and (cam["width"], cam["height"]) == (80, 60)
        np.testing.assert_allclose(info.k.reshape(3, 3), [[cam["fx"], cam["skew"], cam["cx"]], [0, cam["fy"], cam["cy"]],
                                                          [0, 0, 1]], rtol=1e-12)
        np.testing.assert_allclose(info.k.reshape(3, 3), SCENE.K, rtol=1e-12)  # the bag's own CameraInfo
        np.testing.assert_allclose(info.p.reshape(3, 4)[:, :3], info.k.reshape(3, 3))
        assert not info.d.any()
        picture = cv2.imdecode(np.asarray(prev.data, np.uint8), cv2.IMREAD_COLOR)
        # RGB | scan | prediction | the depth's colour bar
        assert prev.format == "jpeg" and picture.shape == (TITLE_HEIGHT + 48, 3 * 64 + BAR_WIDTH + 3 * GAP, 3)
        # the input image and scan as recorded, each with its own header
        i = [0, 1, 3, 4, 5][k]
        assert (image.width, image.height, image.encoding) == (80, 60, "rgb8")
        np.testing.assert_array_equal(np.asarray(image.data).reshape(60, 80, 3), SCENE.rgb(i))
        assert scan.header.frame_id == "laser" and stamp_ns(scan) != stamp_ns(image)
        assert abs(stamp_ns(scan) - stamp_ns(image)) <= 12_500_000
        np.testing.assert_array_equal(scan.ranges, SCENE.wall_ranges())
    summary = json.loads((tmp_path / "depth.summary.json").read_text())
    assert summary["frames_total"] == 6 and summary["frames_written"] == 5 and summary["frames_skipped"] == 1
    assert summary["skipped"] == [{"frame": 2, "stamp": pytest.approx(SCENE.image_times()[2]),
                                   "reason": "no scan within 12.5 ms"}]
    assert summary["model"]["name"] == "example-unet" and summary["model"]["input_method"] == "ref-d"
    assert summary["input_size"] == [48, 64] and summary["interrupted"] is None
    assert summary["source"]["image_topic"] == fr.COLOR_TOPIC and summary["source"]["scan_topic"] == fr.SCAN_TOPIC
    for stage in ("read", "render", "model", "write"):
        assert 0 <= summary["timings_ms"][stage]["p50"] <= summary["timings_ms"][stage]["p95"], stage
    assert summary["frames_per_s"] > 0


def test_ros1_bag_and_folder_outputs(checkpoint: Path, tmp_path: Path) -> None:
    # PNG-compressed colour: the input topic keeps its CompressedImage type and bytes
    bag = fr.write_bag(tmp_path / fr.bag_name("mcap-file"),
                       fr.BagSpec(fmt="mcap-file", color="png", depth=None, scene=SCENE))
    base = ["predict", "--checkpoint", str(checkpoint), "--bag", str(bag), "--no-progress"]
    assert invoke(main, *base, "--out", str(tmp_path / "d.mcap")).exit_code == 0
    res = invoke(main, *base, "--out", str(tmp_path / "d.bag"))
    assert res.exit_code == 0, res.output
    res = invoke(main, *base, "--out", str(tmp_path / "folder"), "--npy")
    assert res.exit_code == 0, res.output
    mcap, ros1 = read_bag(tmp_path / "d.mcap"), read_bag(tmp_path / "d.bag")
    assert set(mcap) == set(ros1)
    for topic in mcap:
        assert len(mcap[topic]) == len(ros1[topic]) == 5, topic
    for (_, a, _), (_, b, _) in zip(mcap["/msdpn/depth"], ros1["/msdpn/depth"], strict=True):
        assert np.array_equal(depth_of(a), depth_of(b)) and stamp_ns(a) == stamp_ns(b)
        assert b.header.frame_id == OPTICAL
    recorded = read_bag(bag)[fr.COLOR_TOPIC]
    for topics in (mcap, ros1):
        for (_, got, kind), (_, want, _) in zip(topics[fr.COLOR_TOPIC], [recorded[i] for i in (0, 1, 3, 4, 5)],
                                                strict=True):
            assert kind == "sensor_msgs/msg/CompressedImage" and got.format == "png"
            assert np.array_equal(got.data, want.data) and stamp_ns(got) == stamp_ns(want)
    for (_, a, _), (_, b, _) in zip(mcap["/msdpn/camera_info"], ros1["/msdpn/camera_info"], strict=True):
        np.testing.assert_array_equal(a.k, b.K)  # ROS 1 spells it K
    assert (tmp_path / "d.summary.json").is_file()
    # the folder: numbered by the recording's images, 2 has no scan
    folder = tmp_path / "folder"
    names = ["000000", "000001", "000003", "000004", "000005"]
    assert sorted(p.stem for p in (folder / "depth_mm").iterdir()) == names
    assert sorted(p.stem for p in (folder / "preview").iterdir()) == names
    for k, name in enumerate(names):
        depth = np.load(folder / "depth_m" / f"{name}.npy")
        assert depth.dtype == np.float32 and np.array_equal(depth, depth_of(mcap["/msdpn/depth"][k][1]))
        png = cv2.imread(str(folder / "depth_mm" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        assert png.dtype == np.uint16 and np.array_equal(png, depth_to_png16(depth))
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["format"] == "folder" and summary["frames_written"] == 5
    assert not list(folder.rglob(".*.tmp"))


def _real_rig(scans: list, path: Path, scene: fr.Scene) -> Path:
    first = scans[0]
    cam = PinholeCamera(fx=40.0, fy=41.0, cx=31.5, cy=24.0, width=scene.width, height=scene.height)
    laser = LaserSpec(first.angle_min, first.angle_increment, len(first.ranges), first.range_min, first.range_max)
    write_rig(path, Rig(cam, RigidTransform.from_matrix(fr.laser_to_optical()), laser))
    return path


REAL = [pytest.param(REAL_EXCERPT, 1, id="committed-excerpt"),
        pytest.param(_SHARED / fr.REAL_HOKUYO if _SHARED else None, 10, id="shared-243-scans",
                     marks=pytest.mark.skipif(_SHARED is None, reason="no shared real data folder"))]


@pytest.mark.parametrize(("real", "every"), REAL)
def test_real_hokuyo_scans_in_every_form(checkpoint: Path, tmp_path: Path, real: Path, every: int) -> None:
    # a real recording's scans, each paired with an image 3 ms after it, geometry from a rig file
    scene = fr.Scene()
    scans = fr.bag_around_real_scans(tmp_path / "real.bag", real, scene)
    rig = _real_rig(scans, tmp_path / "rig.yaml", scene)
    flags = ["--rig", str(rig), "--scan-topic", "right_scan"]  # the recorder's topic: no leading slash
    reference = single_frame_depths(checkpoint, tmp_path / "real.bag", tmp_path, *flags, every=every)
    first = None
    for fmt in FORMS:
        bag = tmp_path / f"real-{fr.bag_name(fmt)}"
        assert len(fr.bag_around_real_scans(bag, real, scene, fmt=fmt)) == len(scans)
        out = tmp_path / f"{fmt}.mcap"
        res = invoke(main, "predict", "--checkpoint", str(checkpoint), "--bag", str(bag), "--out", str(out),
                     "--no-progress", *flags)
        assert res.exit_code == 0, res.output
        depths = [depth_of(m) for _, m, _ in read_bag(out)["/msdpn/depth"]]
        assert len(depths) == len(scans)
        for k, (want, _) in reference.items():
            assert np.array_equal(depths[k], want), (fmt, k)
        if first is None:
            first = depths
        for a, b in zip(first, depths, strict=True):  # every frame, every form: the same depth
            assert np.array_equal(a, b), fmt
        scan_msgs = read_bag(out)["right_scan"]
        for (_, m, _), s in zip(scan_msgs, scans, strict=True):  # no-returns (0, inf) kept
            np.testing.assert_array_equal(m.ranges, s.ranges)
            assert m.header.frame_id == s.header.frame_id and stamp_ns(m) == stamp_ns(s)


def test_store_range_and_split(checkpoint: Path, tiny_store: Path, tmp_path: Path) -> None:
    res = invoke(main, "predict", "--checkpoint", str(checkpoint), "--store", str(tiny_store), "--frames", "3:7",
                 "--out", str(tmp_path / "range"), "--npy", "--no-progress")
    assert res.exit_code == 0, res.output
    for k in range(3, 7):
        res = invoke(main, "predict", "--checkpoint", str(checkpoint), "--store", str(tiny_store), "--frame", str(k),
                     "--out", str(tmp_path / f"one-{k}"))
        assert res.exit_code == 0, res.output
        want = np.load(tmp_path / f"one-{k}" / "depth_m.npy")
        assert np.array_equal(np.load(tmp_path / "range" / "depth_m" / f"{k:06d}.npy"), want), k
        # the store's frames have ground truth: the preview shows it, as single-frame predict's does
        preview = cv2.imread(str(tmp_path / "range" / "preview" / f"{k:06d}.png"))
        assert preview.shape == cv2.imread(str(tmp_path / f"one-{k}" / "preview.png")).shape
    assert sorted(p.name for p in (tmp_path / "range" / "depth_mm").iterdir()) == [f"{k:06d}.png" for k in range(3, 7)]
    res = invoke(main, "predict", "--checkpoint", str(checkpoint), "--store", str(tiny_store), "--split", "test",
                 "--out", str(tmp_path / "test.mcap"), "--progress")
    assert res.exit_code == 0, res.output
    assert "predict: 100%" in res.stderr and "8/8" in res.stderr  # the bar a terminal shows
    summary = json.loads((tmp_path / "test.summary.json").read_text())
    assert summary["frames_written"] == 8 and summary["source"]["split"] == "test"
    topics = read_bag(tmp_path / "test.mcap")
    assert len(topics["/msdpn/depth"]) == 8 and len(topics["/msdpn/input/image"]) == 8
    assert len(topics["/msdpn/input/scan"]) == 8


def test_onnx_backend_agrees_with_pytorch(checkpoint: Path, tmp_path: Path) -> None:
    onnx = tmp_path / "model.onnx"
    assert invoke(main, "export", "--checkpoint", str(checkpoint), "--format", "onnx", "--out", str(onnx)).exit_code == 0
    bag = fr.write_bag(tmp_path / fr.bag_name("ros1"), fr.BagSpec(fmt="ros1", depth=None, scene=SCENE))
    for flag, weights, out in (("--checkpoint", checkpoint, "torch.mcap"), ("--onnx", onnx, "onnx.mcap")):
        res = invoke(main, "predict", flag, str(weights), "--bag", str(bag), "--out", str(tmp_path / out),
                     "--no-progress")
        assert res.exit_code == 0, res.output
    torch_d = [depth_of(m) for _, m, _ in read_bag(tmp_path / "torch.mcap")["/msdpn/depth"]]
    onnx_d = [depth_of(m) for _, m, _ in read_bag(tmp_path / "onnx.mcap")["/msdpn/depth"]]
    assert len(onnx_d) == len(torch_d) == 5
    assert max(float(np.abs(a - b).max()) for a, b in zip(torch_d, onnx_d, strict=True)) <= 1e-3
    summary = json.loads((tmp_path / "onnx.summary.json").read_text())
    assert summary["model"]["backend"] == "onnxruntime" and summary["input_size"] == [48, 64]


def test_bad_input_is_one_line(checkpoint: Path, tiny_store: Path, tmp_path: Path, one_line_error) -> None:
    ck = ["predict", "--checkpoint", str(checkpoint), "--no-progress"]
    out = tmp_path / "o.mcap"
    # no image topic at all
    scans = fr.excerpt_scans(REAL_EXCERPT, tmp_path / "scans.bag", 24)
    one_line_error(invoke(main, *ck, "--bag", str(scans), "--out", str(out)),
                   "scans.bag", "--image-topic", "sensor_msgs/Image or sensor_msgs/CompressedImage: none")
    # no image pairs with a scan: the scans come 50 ms after the images, every 0.5 s (as convert says it)
    lonely = fr.Scene(width=80, height=60, frames=4, scan_period=0.5, scan_offset=0.05)
    bag = fr.write_bag(tmp_path / "lonely.bag", fr.BagSpec(fmt="ros1", depth=None, scene=lonely))
    one_line_error(invoke(main, *ck, "--bag", str(bag), "--out", str(out)),
                   "lonely.bag", f"none of the 4 images of {fr.COLOR_TOPIC} has a scan of /scan within 12.5 ms",
                   "check the topics, or widen --tolerance-ms")
    # a rig for another image size
    good = fr.write_bag(tmp_path / "good.bag", fr.BagSpec(fmt="ros1", depth=None, scene=SCENE))
    rig = tmp_path / "rig.yaml"
    write_rig(rig, Rig(PinholeCamera(40, 40, 30, 22, 64, 48), RigidTransform.from_matrix(fr.laser_to_optical()),
                       LaserSpec(SCENE.angle_min, SCENE.angle_increment, SCENE.beams, 0.02, 20.0)))
    one_line_error(invoke(main, *ck, "--bag", str(good), "--rig", str(rig), "--out", str(out)),
                   "rig.yaml [camera]: camera is 48x64 but", "images in good.bag are 60x80 (HxW)")
    assert not out.exists() and not (tmp_path / "o.mcap.partial").exists()
    # flags of two sources, bad ranges, an existing output, weights that are not an export
    one_line_error(invoke(main, *ck, "--bag", str(good), "--frame", "2", "--out", str(out)), "--frames A:B")
    one_line_error(invoke(main, *ck, "--bag", str(good), "--store", str(tiny_store), "--out", str(out)), "not both")
    one_line_error(invoke(main, *ck, "--store", str(tiny_store), "--frames", "3-7", "--out", str(out)), "'3-7'", "A:B")
    one_line_error(invoke(main, *ck, "--store", str(tiny_store), "--frames", "40:", "--out", str(out)), "16 frames")
    one_line_error(invoke(main, *ck, "--store", str(tiny_store), "--split", "val", "--out", str(out)),
                   "split 'val'", "train (8)")
    out.write_bytes(b"")
    one_line_error(invoke(main, *ck, "--bag", str(good), "--out", str(out)), "o.mcap: exists")
    out.unlink()
    one_line_error(invoke(main, "predict", "--onnx", str(rig), "--bag", str(good), "--out", str(out)),
                   "rig.yaml", "onnxruntime cannot load it")
    one_line_error(invoke(main, *ck, "--onnx", str(rig), "--bag", str(good), "--out", str(out)), "not both")
    assert not out.exists()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_finishes_the_mcap(checkpoint: Path, tmp_path: Path, sig: signal.Signals) -> None:
    scene = fr.Scene(width=80, height=60, frames=400)
    bag = fr.write_bag(tmp_path / "long.bag", fr.BagSpec(fmt="ros1", depth=None, camera_info=True, scene=scene))
    out = tmp_path / "long.mcap"
    cmd = [sys.executable, "-m", "msdpn_bench.cli", "predict", "--checkpoint", str(checkpoint), "--bag", str(bag),
           "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    lines = []
    for line in proc.stderr:  # a log gets a line per 100 frames: interrupt after the first
        lines.append(line)
        if line.startswith("predict: 100/400 frames"):
            proc.send_signal(sig)
            break
    stdout, _ = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, (proc.returncode, lines, stdout)
    assert f"interrupted by {sig.name}" in stdout
    summary = json.loads((tmp_path / "long.summary.json").read_text())
    written = summary["frames_written"]
    assert summary["interrupted"] == sig.name and 100 <= written < 400
    assert summary["frames_not_reached"] == 400 - written
    topics = read_bag(out)  # finished: rosbags reads its index, every frame that was written
    assert len(topics["/msdpn/depth"]) == len(topics["/msdpn/camera_info"]) == written
    assert not (tmp_path / "long.mcap.partial").exists()


def test_a_cut_mcap_predicts_its_complete_frames(checkpoint: Path, tmp_path: Path) -> None:
    # a robot's recording cut off mid-write: no summary, no footer; 0.3 MB frames, a few chunks
    scene = fr.Scene(width=320, height=240, frames=12)
    bag = fr.write_bag(tmp_path / "robot.mcap", fr.BagSpec(fmt="mcap-file", depth=None, scene=scene))
    res = invoke(main, "predict", "--checkpoint", str(checkpoint), "--bag", str(bag), "--out",
                 str(tmp_path / "whole.mcap"), "--no-progress")
    assert res.exit_code == 0, res.output
    whole = [depth_of(m) for _, m, _ in read_bag(tmp_path / "whole.mcap")["/msdpn/depth"]]
    data = bag.read_bytes()
    bag.write_bytes(data[: len(data) * 6 // 10])
    res = invoke(main, "predict", "--checkpoint", str(checkpoint), "--bag", str(bag), "--out",
                 str(tmp_path / "cut.mcap"), "--no-progress")
    assert res.exit_code == 0, res.output  # the frames written are good
    (line,) = [x for x in res.stderr.splitlines() if "cut off mid-write" in x]
    assert line.startswith(f"{bag}: ") and "complete messages, up to its last complete chunk" in line, line
    got = [depth_of(m) for _, m, _ in read_bag(tmp_path / "cut.mcap")["/msdpn/depth"]]
    assert 0 < len(got) < len(whole) and f"wrote {len(got)} frames" in res.stdout
    for a, b in zip(got, whole, strict=False):  # the uncut recording's first frames
        assert np.array_equal(a, b)
    res = invoke(main, "predict", "--checkpoint", str(checkpoint), "--bag", str(bag), "--out",
                 str(tmp_path / "strict.mcap"), "--no-progress", "--strict")
    assert res.exit_code == 1 and len(res.output.strip().splitlines()) == 1, res.output
    assert "cut short or damaged" in res.output and "--strict refuses it" in res.output
    assert not (tmp_path / "strict.mcap").exists()
