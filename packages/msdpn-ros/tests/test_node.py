"""The node through a real roscore: a real Hokuyo recording played into it, its depth read back.

Each test starts a roscore on a free port of 127.0.0.1, the node (``msdpn-ros``, the console
script) and a client (:mod:`msdpn_test_helpers.ros.client`) as processes, and stops them after. The
depth the node publishes must be what single-frame ``msdpn-bench predict`` writes for the same
image, scan and rig, within 1e-4 m, with the image's stamp and frame.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
import xmlrpc.client
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main as bench_main
from msdpn_bench.pictures import BAR_WIDTH, GAP, TITLE_HEIGHT
from msdpn_bench.predict import load_predictor
from msdpn_bench.predict.sources import frame_from_files
from msdpn_bench.testing import untrained_checkpoint
from msdpn_core.calibration import LaserSpec, Rig, read_rig, write_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.transform import RigidTransform
from msdpn_data.testing import bags as fr
from msdpn_data.testing import recorded
from msdpn_ros.health import REASONS
from msdpn_test_helpers.real import shared_data_dir
from msdpn_test_helpers.ros import bad_messages as bm
from msdpn_test_helpers.ros.processes import client, node, running_client
from rosbags.highlevel import AnyReader

pytestmark = pytest.mark.usefixtures("one_thread")

ROOT = Path(__file__).resolve().parents[3]
EXCERPT = ROOT / "packages" / "msdpn-data" / "tests" / "data" / fr.HOKUYO_EXCERPT
_SHARED = shared_data_dir(Path(__file__))
REAL_BAGS = [pytest.param(EXCERPT, "checkpoint", id="committed-excerpt-eager"),
             pytest.param(EXCERPT, "onnx", id="committed-excerpt-onnx"),
             pytest.param(_SHARED / fr.REAL_HOKUYO if _SHARED else None, "checkpoint", id="shared-243-scans-eager",
                          marks=pytest.mark.skipif(_SHARED is None, reason="no shared real data folder"))]
#: The size the test model predicts at.
SIZE = (48, 64)
#: Images twice the model's size: the published camera is the rig's, resized.
SCENE = fr.Scene(width=2 * SIZE[1], height=2 * SIZE[0])
OPTICAL = "camera_color_optical_frame"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained 2-stage MSDPN with ref-d, predicting at :data:`SIZE`."""
    return untrained_checkpoint(tmp_path_factory.mktemp("ckpt") / "msdpn.safetensors", input_method="ref-d",
                                size=SIZE, model_args={"stages": 2})


@pytest.fixture(scope="module")
def weights(checkpoint: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The checkpoint, and its ONNX file written by ``msdpn-bench export``, by ``--`` flag."""
    onnx = tmp_path_factory.mktemp("onnx") / "msdpn.onnx"
    res = CliRunner().invoke(bench_main, ["export", "--checkpoint", str(checkpoint), "--format", "onnx",
                                          "--out", str(onnx)])
    assert res.exit_code == 0, res.output
    return {"checkpoint": checkpoint, "onnx": onnx}


def real_bag(tmp: Path, real: Path) -> tuple[Path, Path, list[tuple[int, np.ndarray, np.ndarray]]]:
    """The real recording's scans, each with an image 3 ms after it, and a rig file; returns the
    bag, the rig and per frame ``(image stamp ns, rgb, ranges)``."""
    scans = fr.bag_around_real_scans(tmp / "real.bag", real, SCENE)
    first = scans[0]
    cam = PinholeCamera(fx=80.0, fy=82.0, cx=63.5, cy=48.0, width=SCENE.width, height=SCENE.height)
    laser = LaserSpec(first.angle_min, first.angle_increment, len(first.ranges), first.range_min, first.range_max)
    write_rig(tmp / "rig.yaml", Rig(cam, RigidTransform.from_matrix(fr.laser_to_optical()), laser))
    frames = [(s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec + 3_000_000, SCENE.rgb(i),
               np.asarray(s.ranges, np.float32)) for i, s in enumerate(scans)]
    return tmp / "real.bag", tmp / "rig.yaml", frames


def predicted(weights: Path, rig: Path, frames: list[tuple[int, np.ndarray, np.ndarray]], tmp: Path,
              kind: str = "checkpoint", output_size: str = "camera") -> dict[int, np.ndarray]:
    """Single-frame ``predict``'s depth of each frame (image PNG + scan .npy + rig file), by
    stamp, with ``weights`` a ``checkpoint`` or an ``onnx`` file, at ``output_size``."""
    tmp.mkdir(exist_ok=True)
    predictor = load_predictor(**{kind: weights})
    out = {}
    for stamp, rgb, ranges in frames:
        image, scan = tmp / f"{stamp}.png", tmp / f"{stamp}.npy"
        cv2.imwrite(str(image), rgb[:, :, ::-1])
        np.save(scan, ranges)
        out[stamp] = predictor.predict_frame(frame_from_files(image, scan, rig)).at(output_size)[0]
    # the functions are the command's: its file for the first frame is the same depth
    stamp = frames[0][0]
    res = CliRunner().invoke(bench_main, ["predict", f"--{kind}", str(weights), "--image", str(tmp / f"{stamp}.png"),
                                          "--scan", str(tmp / f"{stamp}.npy"), "--rig", str(rig), "--out", str(tmp / "cli"),
                                          "--output-size", output_size])
    assert res.exit_code == 0, res.output
    np.testing.assert_array_equal(np.load(tmp / "cli" / "depth_m.npy"), out[stamp])
    return out


def client_args(mode: str, bag: Path, out: Path, wait: list[str], frame_timeout: float,
                image_topic: str = fr.COLOR_TOPIC) -> list[str]:
    return [mode, "--bag", str(bag), "--out", str(out), "--image-topic", image_topic,
            "--frame-timeout", str(frame_timeout), *[a for t in wait for a in ("--wait", t)]]


def play(env: dict[str, str], tmp: Path, node_args: list[str], mode: str, bag: Path, wait: list[str],
         frame_timeout: float = 60.0) -> tuple[dict[str, np.ndarray], str, int]:
    """Run the node, play ``bag`` into it; returns what it published, its output and exit code."""
    log = tmp / "node.log"
    with node(env, node_args, log) as proc:
        res = client(env, client_args(mode, bag, tmp / "out.npz", wait, frame_timeout), timeout=900)
        assert res.returncode == 0, res.stderr[-3000:] + log.read_text()[-3000:]
    with np.load(tmp / "out.npz") as data:
        return dict(data), log.read_text(), proc.returncode


def counts(log: str) -> dict[str, int]:
    """The node's closing line of counts (``images 24, scans 24, ...``)."""
    (line,) = [x for x in log.splitlines() if x.startswith("msdpn-ros: images ")]
    return {k: int(v) for k, v in re.findall(r"([a-z]+) (\d+)", line)}


def check_published(data: dict[str, np.ndarray], want: dict[int, np.ndarray], camera: PinholeCamera) -> None:
    """Every output has its image's stamp and frame; depth is REP 118 32FC1, of ``camera``'s size,
    and equals ``want``; ``~camera_info`` is ``camera``'s."""
    stamps = data["depth_stamp"]
    assert len(stamps) > 0 and set(stamps) <= set(want)
    assert list(data["depth_frame_id"]) == [OPTICAL] * len(stamps)
    assert list(data["depth_encoding"]) == ["32FC1"] * len(stamps)
    assert (data["depth_size"] == camera.size).all() and (data["depth_step"] == 4 * camera.width).all()
    assert not data["depth_bigendian"].any()
    for stamp, values in zip(stamps, data["depth_values"], strict=True):
        np.testing.assert_allclose(values, want[stamp], rtol=0, atol=1e-4)
    # ~camera_info: the depth image's camera (the rig's; at the model's size, the rig's resized), no distortion
    assert list(data["info_stamp"]) == list(stamps) and list(data["info_frame_id"]) == [OPTICAL] * len(stamps)
    assert (data["info_size"] == camera.size).all()
    np.testing.assert_allclose(data["info_K"], np.tile(camera.K.reshape(-1), (len(stamps), 1)), atol=1e-9)
    np.testing.assert_allclose(data["info_P"].reshape(-1, 3, 4)[:, :, :3], data["info_K"].reshape(-1, 3, 3))
    assert not data["info_P"].reshape(-1, 3, 4)[:, :, 3].any() and not data["info_D"].any()
    assert list(data["info_distortion_model"]) == ["plumb_bob"] * len(stamps)


@pytest.mark.slow
@pytest.mark.parametrize(("real", "kind"), REAL_BAGS)
def test_depth_of_a_real_recording_equals_predict(ros_master: dict[str, str], weights: dict[str, Path],
                                                  tmp_path: Path, real: Path, kind: str) -> None:
    bag, rig, frames = real_bag(tmp_path, real)
    want = predicted(weights[kind], rig, frames, tmp_path / "predict", kind)
    # flags and private parameters mixed: both are the node's parameters
    data, log, code = play(ros_master, tmp_path, [f"--{kind}", str(weights[kind]), "--image-topic", fr.COLOR_TOPIC,
                                                   "--scan-topic", "right_scan", f"_rig:={rig}", "_preview:=true",
                                                   "_slop:=0.02"],
                           "lockstep", bag, [fr.COLOR_TOPIC, "right_scan"])
    assert code == 0, log
    assert ("onnxruntime on CPUExecutionProvider" if kind == "onnx" else "pytorch on cpu") in log
    sent = [f[0] for f in frames]
    assert list(data["sent"]) == sent and list(data["depth_stamp"]) == sent  # every frame, in order
    # at the camera's size, with the rig's camera, by default
    assert read_rig(rig).camera.size == (SCENE.height, SCENE.width)
    check_published(data, want, read_rig(rig).camera)
    if kind == "onnx":  # and the two backends agree within the export's own check
        eager = predicted(weights["checkpoint"], rig, frames[:3], tmp_path / "eager")
        for stamp, depth in eager.items():
            np.testing.assert_allclose(want[stamp], depth, rtol=0, atol=1e-3)
    # ~preview: what predict writes beside its depth (RGB | scan | prediction | colour bar), as JPEG
    assert list(data["preview_stamp"]) == sent and list(data["preview_format"]) == ["jpeg"] * len(sent)
    assert (data["preview_size"] == (TITLE_HEIGHT + SIZE[0], 3 * SIZE[1] + BAR_WIDTH + 3 * GAP)).all()
    n = counts(log)
    assert (n["images"], n["scans"], n["pairs"], n["published"]) == (len(sent),) * 4
    assert n["stale"] == n["unpaired"] == n["uncalibrated"] == 0


def test_rig_from_tf_static_and_camera_info(ros_master: dict[str, str], checkpoint: Path, tmp_path: Path) -> None:
    # a bag as a robot records it: CameraInfo beside the image, the tf tree on /tf_static
    scene = fr.Scene(width=SCENE.width, height=SCENE.height, frames=6)
    bag = fr.write_bag(tmp_path / "robot.bag", fr.BagSpec(fmt="ros1", depth=None, scene=scene))
    # the rig composed by hand: K, the tf chain laser -> base_link -> camera, gravity = -z of base_link
    laser = LaserSpec(scene.angle_min, scene.angle_increment, scene.beams, 0.02, 20.0)
    rig = Rig(PinholeCamera.from_matrix(scene.K, scene.width, scene.height),
              RigidTransform.from_matrix(fr.laser_to_optical()), laser, fr.base_to("laser")[:3, :3].T @ [0, 0, -1])
    write_rig(tmp_path / "rig.yaml", rig)
    # each image pairs with the scan 3 ms after it (the scans are 25 ms apart)
    scan_times = scene.scan_times()
    assert all(np.min(np.abs(scan_times - t)) == pytest.approx(0.003, abs=1e-6) for t in scene.image_times())
    frames = [(int(round(t * 1e9)), scene.rgb(i), scene.wall_ranges()) for i, t in enumerate(scene.image_times())]
    want = predicted(checkpoint, tmp_path / "rig.yaml", frames, tmp_path / "predict")
    data, log, code = play(ros_master, tmp_path, ["--checkpoint", str(checkpoint), "--image-topic", fr.COLOR_TOPIC,
                                                   "--scan-topic", fr.SCAN_TOPIC],
                           "lockstep", bag, [fr.COLOR_TOPIC, fr.SCAN_TOPIC, fr.INFO_TOPIC], frame_timeout=10)
    assert code == 0, log
    assert f"rig from {fr.INFO_TOPIC} + /tf_static" in log
    n = counts(log)
    # the first image may be paired before its CameraInfo arrives (their topics race): it waits, counted
    assert n["pairs"] == 6 and n["uncalibrated"] <= 1 and n["published"] == 6 - n["uncalibrated"]
    assert list(data["depth_stamp"]) == [f[0] for f in frames][n["uncalibrated"]:]
    check_published(data, want, rig.camera)


def listed(env: dict[str, str], topic: str, timeout: float = 60.0) -> None:
    """Wait until the master lists ``topic`` as published."""
    master = xmlrpc.client.ServerProxy(env["ROS_MASTER_URI"])
    deadline = time.monotonic() + timeout
    while not any(t == topic for t, _ in master.getPublishedTopics("/test", "")[2]):
        assert time.monotonic() < deadline, f"{topic} is not published"
        time.sleep(0.2)


def test_a_robots_recording_through_image_transport(ros_master: dict[str, str], checkpoint: Path,
                                                    tmp_path: Path) -> None:
    """JPEG on /camera/color/image_raw/compressed asked for as /camera/color/image_raw, CameraInfo
    beside image_raw, the real 7.5 Hz scans on /scan: depth at the camera's 480x640, with its
    CameraInfo, as predict --bag writes it."""
    rec = recorded.write_recording(tmp_path / "lab.bag", EXCERPT)
    slop = ["--tolerance-ms", "70"]  # every image of the 15 Hz camera pairs with a scan of the 7.5 Hz laser
    out = tmp_path / "predicted.mcap"
    res = CliRunner().invoke(bench_main, ["predict", "--checkpoint", str(checkpoint), "--bag", str(rec.path),
                                          "--image-topic", fr.COLOR_TOPIC, *slop, "--out", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    want = {}
    with AnyReader([out]) as reader:
        for conn, _, raw in reader.messages([c for c in reader.connections if c.topic == "/msdpn/depth"]):
            m = reader.deserialize(raw, conn.msgtype)
            want[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec] = np.frombuffer(
                np.asarray(m.data, np.uint8).tobytes(), "<f4").reshape(m.height, m.width)
    assert len(want) == rec.image_stamps.size
    log, got = tmp_path / "node.log", tmp_path / "out.npz"
    args = client_args("lockstep", rec.path, got, [recorded.COMPRESSED_TOPIC, fr.SCAN_TOPIC, fr.INFO_TOPIC], 10,
                       recorded.COMPRESSED_TOPIC)
    with running_client(ros_master, args, tmp_path / "client.log") as player:
        listed(ros_master, recorded.COMPRESSED_TOPIC)  # the node finds the topics the master lists at its start
        with node(ros_master, ["--checkpoint", str(checkpoint), "--image-topic", fr.COLOR_TOPIC,
                               "--scan-topic", fr.SCAN_TOPIC, "_slop:=0.07"], log) as proc:
            assert player.wait(900) == 0, (tmp_path / "client.log").read_text()[-3000:] + log.read_text()[-3000:]
    text = log.read_text()
    assert proc.returncode == 0 and "Traceback" not in text, text
    assert (f"image topic {recorded.COMPRESSED_TOPIC}: image_transport's compressed transport of {fr.COLOR_TOPIC}, "
            f"which is not there") in text
    assert f"rig from {fr.INFO_TOPIC} + /tf_static" in text and "at the camera's size" in text
    n = counts(text)
    assert n["pairs"] == rec.image_stamps.size and n["uncalibrated"] <= 1, text
    with np.load(got) as data:
        data = dict(data)
    assert len(data["depth_stamp"]) == rec.image_stamps.size - n["uncalibrated"]
    check_published(data, want, PinholeCamera.from_matrix(recorded.SCENE.K, 640, 480))


def test_stale_pairs_are_dropped_and_counted(ros_master: dict[str, str], checkpoint: Path, tmp_path: Path) -> None:
    bag, rig, frames = real_bag(tmp_path, EXCERPT)
    want = predicted(checkpoint, rig, frames, tmp_path / "predict", output_size="model")
    # all 24 frames at once: far faster than the model; the depth at the model's size
    data, log, code = play(ros_master, tmp_path, ["--checkpoint", str(checkpoint), "--rig", str(rig),
                                                   "--image-topic", fr.COLOR_TOPIC, "--scan-topic", "right_scan",
                                                   "_output_size:=model"],
                           "burst", bag, [fr.COLOR_TOPIC, "right_scan"])
    assert code == 0, log
    n = counts(log)
    stamps = list(data["depth_stamp"])
    # every image has its scan: each is published or stale (superseded waiting, or in the queue)
    assert n["images"] == len(frames) and n["published"] == len(stamps) and n["unpaired"] == 0, log
    assert n["stale"] >= 1 and n["published"] + n["stale"] == len(frames), log
    assert stamps == sorted(set(stamps))  # never an older frame after a newer one
    assert stamps[-1] == frames[-1][0]  # the latest pair wins
    assert re.search(r"dropped \d+ stale pairs so far .*last dropped image stamp \d+\.\d+", log)
    camera = load_predictor(checkpoint).renderer(read_rig(rig), rig).camera
    assert camera.size == SIZE and "at the model's size, 48x64" in log
    check_published(data, want, camera)


def failing(env: dict[str, str], tmp: Path, node_args: list[str], bag: Path, wait: list[str]) -> str:
    """Play ``bag`` into the node until it stops by itself with exit code 1; returns its output."""
    log = tmp / "node.log"
    with node(env, node_args, log) as proc, running_client(env, client_args("lockstep", bag, tmp / "out.npz", wait, 3),
                                                           tmp / "client.log"):
        assert proc.wait(120) == 1
    return log.read_text()


def _one_error_line(log: str, *needles: str) -> None:
    lines = [x for x in log.splitlines() if x.startswith("error: ")]
    assert len(lines) == 1 and "Traceback" not in log, log
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.mark.slow
def test_bad_input_is_one_line(ros_master: dict[str, str], checkpoint: Path, tmp_path: Path) -> None:
    scene = fr.Scene(width=SCENE.width, height=SCENE.height, frames=2)
    bag = fr.write_bag(tmp_path / "robot.bag", fr.BagSpec(fmt="ros1", depth=None, scene=scene))
    base = ["--checkpoint", str(checkpoint), "--image-topic", fr.COLOR_TOPIC]
    # (images of another size than the rig's camera are bad frames, skipped: see below)
    small = tmp_path / "small.yaml"
    laser = LaserSpec(scene.angle_min, scene.angle_increment, scene.beams, 0.02, 20.0)
    write_rig(small, Rig(PinholeCamera(40, 40, 31.5, 23.5, 64, 48), RigidTransform.identity(), laser))
    # a topic of another type than the node takes (listed by the master, or seen in its first message)
    _one_error_line(failing(ros_master, tmp_path, [*base, "--scan-topic", fr.INFO_TOPIC, "--rig", str(small)], bag,
                            [fr.COLOR_TOPIC, fr.INFO_TOPIC]),
                    f"{fr.INFO_TOPIC} is a sensor_msgs/CameraInfo topic; msdpn-ros takes sensor_msgs/LaserScan "
                    "there (--scan-topic)")
    # parameters and files refused at start-up, before any message
    broken = tmp_path / "broken.yaml"
    broken.write_text("msdpn_rig: 1\ncamera: [1, 2\n")
    for k, (args, needles) in enumerate([
        ([*base], ["no scan topic: pass --scan-topic T or _scan_topic:=T"]),
        ([*base, "--scan-topic", fr.SCAN_TOPIC, "_slop:=soon"], ["slop must be seconds >= 0", "'soon'"]),
        ([*base, "--scan-topic", fr.SCAN_TOPIC, "_max_failures:=-1"], ["max_failures must be a whole number >= 1"]),
        ([*base, "--scan-topic", fr.SCAN_TOPIC, "--rig", str(broken)], [str(broken)]),
        (["--onnx", str(tmp_path / "none.onnx"), *base[2:], "--scan-topic", fr.SCAN_TOPIC],
         [f"{tmp_path / 'none.onnx'}: no such ONNX file"]),
    ]):
        # a node of its own name each: private parameters stay on the parameter server after it
        with node(ros_master, [*args, f"__name:=msdpn_ros_{k}"], tmp_path / "start.log") as proc:
            assert proc.wait(120) == 1
        _one_error_line((tmp_path / "start.log").read_text(), *needles)


#: msdpn-ros's command in a process of its own: its exit code, and whether torch was imported.
REFUSED = """
import sys
from msdpn_ros.system import add_debian_fallback
add_debian_fallback()
from msdpn_ros.cli import main
try:
    main(sys.argv[1:])
except SystemExit as exc:
    print(exc.code, "torch" in sys.modules)
"""


def test_parameters_are_refused_before_the_model_is_imported(ros_master: dict[str, str], tmp_path: Path) -> None:
    # the start checks them first (msdpn_ros.startup): torch and the predictor take seconds to import
    done = subprocess.run([sys.executable, "-c", REFUSED, "--checkpoint", str(tmp_path / "c.safetensors"),
                           "--image-topic", fr.COLOR_TOPIC], env=ros_master, capture_output=True, text=True,
                          timeout=120)
    assert done.stdout.split() == ["1", "False"], done.stdout + done.stderr
    _one_error_line(done.stderr, "no scan topic")


def bag_depths(weights: Path, rig: Path, bag: Path, image_topic: str, tmp: Path) -> dict[int, np.ndarray]:
    """``msdpn-bench predict --bag``'s depth of each frame of ``bag``, by image stamp (ns)."""
    out = tmp / "predicted.mcap"
    res = CliRunner().invoke(bench_main, ["predict", "--checkpoint", str(weights), "--bag", str(bag), "--rig", str(rig),
                                          "--image-topic", image_topic, "--scan-topic", "right_scan", "--out", str(out),
                                          "--no-progress"])
    assert res.exit_code == 0, res.output
    depths = {}
    with AnyReader([out]) as reader:
        for conn, _, raw in reader.messages([c for c in reader.connections if c.topic == "/msdpn/depth"]):
            m = reader.deserialize(raw, conn.msgtype)
            depths[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec] = np.frombuffer(
                np.asarray(m.data, np.uint8).tobytes(), "<f4").reshape(m.height, m.width)
    return depths


@pytest.mark.parametrize("compressed", [False, True], ids=["raw-images", "compressed-images"])
def test_bad_messages_are_skipped_counted_and_on_diagnostics(ros_master: dict[str, str], checkpoint: Path,
                                                             tmp_path: Path, compressed: bool) -> None:
    # good frames, then each bad message, then a scan with no returns, one with no beams, good frames
    bags = bm.robot_bags(tmp_path, EXCERPT, SCENE, compressed)
    _, rig, _ = real_bag(tmp_path, EXCERPT)
    want = bag_depths(checkpoint, rig, bags.reference, bags.image_topic, tmp_path)
    assert sorted(want) == bags.published
    log, out = tmp_path / "node.log", tmp_path / "out.npz"
    with node(ros_master, ["--checkpoint", str(checkpoint), "--image-topic", bags.image_topic,
                           "--scan-topic", "right_scan", "--rig", str(rig)], log) as proc:
        res = client(ros_master, client_args("lockstep", bags.played, out, [bags.image_topic, "right_scan"], 60,
                                             bags.image_topic), timeout=900)
        assert res.returncode == 0, res.stderr[-3000:] + log.read_text()[-3000:]
        assert proc.poll() is None, log.read_text()  # still up after every bad message
    text = log.read_text()
    assert proc.returncode == 0 and "Traceback" not in text and "error: " not in text, text
    with np.load(out) as data:
        data = dict(data)
    # every frame after the bad ones published, as predict --bag predicts it
    assert list(data["depth_stamp"]) == bags.published, text
    for stamp, values in zip(data["depth_stamp"], data["depth_values"], strict=True):
        np.testing.assert_allclose(values, want[stamp], rtol=0, atol=1e-4)
    # each reason logged once (the second scan layout within the few seconds is only counted)
    for reason in bags.skipped:
        assert re.search(rf"skipped 1 frame so far for {reason} on \S+: ", text), (reason, text)
    assert "skipped 2 frames so far" not in text
    if not compressed:  # the line names the rig file and the topic, as the rig's rules say it
        small = f"{SCENE.height // 2}x{SCENE.width // 2}"
        assert f"{rig} [camera]: camera is {SCENE.height}x{SCENE.width} but {fr.COLOR_TOPIC} images are {small}" in text
        assert "stamp backwards on /camera/color/image_raw: stamp " in text
        assert "unsupported encoding on /camera/color/image_raw: colour encoding '16UC1' is not supported" in text
    else:  # the 200 KB PNG and JPEG of 15000x15000 pixels: refused from their header, undecoded
        assert f"{rig} [camera]: camera is {SCENE.height}x{SCENE.width} but {bags.image_topic} images are 15000x15000" in text
    # /diagnostics: WARN while frames failed, OK after; the skip counts, by reason
    diagnostics = dict(zip(data["diagnostics_keys"], data["diagnostics_values"], strict=True))
    assert diagnostics["published"] == str(len(bags.published))
    for reason in REASONS:
        assert diagnostics[f"skipped {reason}"] == str(bags.skipped.get(reason, 0)), reason
    for key in ("stale", "unpaired", "uncalibrated"):
        assert diagnostics[key] == "0"
    assert float(diagnostics["last latency ms"]) > 0 and float(diagnostics["rate Hz"]) >= 0
    levels = list(data["diagnostics_level"])
    assert 1 in levels and levels[-1] == 0, levels
    # the counts at exit add the skipped frames by reason
    n = counts(text)
    assert n["published"] == len(bags.published) and n["skipped"] == sum(bags.skipped.values()), text
    assert f"skipped {sum(bags.skipped.values())} (" in text


def test_max_failures_stops_the_node_and_missing_diagnostics_are_said_once(
        ros_master: dict[str, str], checkpoint: Path, tmp_path: Path) -> None:
    bags = bm.robot_bags(tmp_path, EXCERPT, SCENE)
    _, rig, _ = real_bag(tmp_path, EXCERPT)
    # diagnostic_msgs not installed: a package of that name that does not import, first on the path
    hidden = tmp_path / "hidden" / "diagnostic_msgs"
    hidden.mkdir(parents=True)
    (hidden / "__init__.py").write_text("raise ImportError('not installed (hidden by the test)')\n")
    text = failing(ros_master | {"PYTHONPATH": str(hidden.parent)}, tmp_path,
                   ["--checkpoint", str(checkpoint), "--image-topic", fr.COLOR_TOPIC, "--scan-topic", "right_scan",
                    "--rig", str(rig), "--max-failures", "2"], bags.played, [fr.COLOR_TOPIC, "right_scan"])
    # the two bad images after the three good ones: the second of them stops the node
    _one_error_line(text, "2 frames in a row failed (--max-failures 2); the last: /camera/color/image_raw: "
                    "short image data")
    assert text.count("publishes no /diagnostics: diagnostic_msgs does not import") == 1, text
    n = counts(text)
    assert n["published"] == 3 and n["skipped"] == 2, text


@pytest.mark.slow
def test_an_int8_file_at_precision_auto(ros_master: dict[str, str], checkpoint: Path, tmp_path: Path) -> None:
    from msdpn_bench.predict.precision import TRIAL_FRAMES
    from msdpn_data.testing.stores import make_store

    store = make_store(tmp_path / "calibration.h5", frames=4, sequences=1, size=SIZE)
    int8 = tmp_path / "msdpn.int8.onnx"
    res = CliRunner().invoke(bench_main, ["export", "--checkpoint", str(checkpoint), "--format", "onnx", "--quantize",
                                          "int8", "--calibrate", str(store), "--calibrate-frames", "2", "--out", str(int8)])
    assert res.exit_code == 0, res.output
    bag, rig, frames = real_bag(tmp_path, EXCERPT)
    # auto, the node's default: the int8 file against the checkpoint it was exported from
    data, log, code = play(ros_master, tmp_path, ["--onnx", str(int8), "--image-topic", fr.COLOR_TOPIC,
                                                   "--scan-topic", "right_scan", f"_rig:={rig}", "_slop:=0.02"],
                           "lockstep", bag, [fr.COLOR_TOPIC, "right_scan"])
    assert code == 0, log
    (line,) = [x for x in log.splitlines() if "precision auto: " in x]
    chosen = re.search(r"precision auto: (\w+) ", line).group(1)
    assert chosen in ("int8", "fp32") and "int8 " in line and "fp32 " in line, line
    sent = [f[0] for f in frames]
    assert list(data["depth_stamp"]) == sent
    trial = TRIAL_FRAMES + 1  # the frames every variant ran on get fp32's depth; then the chosen one's
    fp32 = predicted(checkpoint, rig, frames[:trial], tmp_path / "fp32")
    after = predicted(int8 if chosen == "int8" else checkpoint, rig, frames[trial:], tmp_path / "chosen",
                      "onnx" if chosen == "int8" else "checkpoint")
    for stamp, values in zip(sent, data["depth_values"], strict=True):
        np.testing.assert_allclose(values, (fp32 | after)[stamp], rtol=0, atol=1e-4)
