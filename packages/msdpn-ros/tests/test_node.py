"""The node through a real roscore: a real Hokuyo recording played into it, its depth read back.

Each test starts a roscore on a free port of 127.0.0.1, the node (``msdpn-ros``, the console
script) and a client (:mod:`msdpn_ros.testing.client`) as processes, and stops them after. The
depth the node publishes must be what single-frame ``msdpn-bench predict`` writes for the same
image, scan and rig, within 1e-4 m, with the image's stamp and frame.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main as bench_main
from msdpn_bench.predict import predict_sample, predictor_from_checkpoint, sample_from_files
from msdpn_core.calibration import LaserSpec, Rig, read_rig, write_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.transform import RigidTransform
from msdpn_data.testing import bags as fr
from msdpn_data.testing.real import shared_data_dir
from msdpn_ros.testing.models import untrained_checkpoint
from msdpn_ros.testing.processes import client, node

ROOT = Path(__file__).resolve().parents[3]
EXCERPT = ROOT / "packages" / "msdpn-data" / "tests" / "data" / fr.HOKUYO_EXCERPT
_SHARED = shared_data_dir(Path(__file__))
REAL_BAGS = [pytest.param(EXCERPT, id="committed-excerpt"),
             pytest.param(_SHARED / fr.REAL_HOKUYO if _SHARED else None, id="shared-243-scans",
                          marks=pytest.mark.skipif(_SHARED is None, reason="no shared real data folder"))]
#: The size the test model predicts at.
SIZE = (48, 64)
#: Images twice the model's size: the published camera is the rig's, resized.
SCENE = fr.Scene(width=2 * SIZE[1], height=2 * SIZE[0])
OPTICAL = "camera_color_optical_frame"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained 2-stage MSDPN with ref-d, predicting at :data:`SIZE`."""
    return untrained_checkpoint(tmp_path_factory.mktemp("ckpt") / "msdpn.safetensors", SIZE)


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


def predicted(checkpoint: Path, rig: Path, frames: list[tuple[int, np.ndarray, np.ndarray]],
              tmp: Path) -> dict[int, np.ndarray]:
    """Single-frame ``predict``'s depth of each frame (image PNG + scan .npy + rig file), by stamp."""
    tmp.mkdir(exist_ok=True)
    predictor = predictor_from_checkpoint(checkpoint)
    out = {}
    for stamp, rgb, ranges in frames:
        image, scan = tmp / f"{stamp}.png", tmp / f"{stamp}.npy"
        cv2.imwrite(str(image), rgb[:, :, ::-1])
        np.save(scan, ranges)
        out[stamp] = predict_sample(predictor, sample_from_files(predictor, image, scan, rig))
    # the functions are the command's: its file for the first frame is the same depth
    stamp = frames[0][0]
    res = CliRunner().invoke(bench_main, ["predict", "--checkpoint", str(checkpoint), "--image", str(tmp / f"{stamp}.png"),
                                          "--scan", str(tmp / f"{stamp}.npy"), "--rig", str(rig), "--out", str(tmp / "cli")])
    assert res.exit_code == 0, res.output
    np.testing.assert_array_equal(np.load(tmp / "cli" / "depth_m.npy"), out[stamp])
    return out


def play(env: dict[str, str], tmp: Path, node_args: list[str], mode: str, bag: Path, wait: list[str],
         frame_timeout: float = 60.0) -> tuple[dict[str, np.ndarray], str, int]:
    """Run the node, play ``bag`` into it; returns what it published, its output and exit code."""
    log = tmp / "node.log"
    with node(env, node_args, log) as proc:
        res = client(env, [mode, "--bag", str(bag), "--out", str(tmp / "out.npz"), "--image-topic", fr.COLOR_TOPIC,
                           "--frame-timeout", str(frame_timeout), *[a for t in wait for a in ("--wait", t)]],
                     timeout=900)
        assert res.returncode == 0, res.stderr[-3000:] + log.read_text()[-3000:]
    with np.load(tmp / "out.npz") as data:
        return dict(data), log.read_text(), proc.returncode


def counts(log: str) -> dict[str, int]:
    """The node's closing line of counts (``images 24, scans 24, ...``)."""
    (line,) = [x for x in log.splitlines() if x.startswith("msdpn-ros: images ")]
    return {k: int(v) for k, v in re.findall(r"([a-z]+) (\d+)", line)}


def check_published(data: dict[str, np.ndarray], want: dict[int, np.ndarray], camera: PinholeCamera) -> None:
    """Every output has its image's stamp and frame; depth is REP 118 32FC1 and equals ``want``."""
    stamps = data["depth_stamp"]
    assert len(stamps) > 0 and set(stamps) <= set(want)
    assert list(data["depth_frame_id"]) == [OPTICAL] * len(stamps)
    assert list(data["depth_encoding"]) == ["32FC1"] * len(stamps)
    assert (data["depth_size"] == SIZE).all() and (data["depth_step"] == 4 * SIZE[1]).all()
    assert not data["depth_bigendian"].any()
    for stamp, values in zip(stamps, data["depth_values"], strict=True):
        np.testing.assert_allclose(values, want[stamp], rtol=0, atol=1e-4)
    # ~camera_info: the predicted image's camera (the rig's, resized), no distortion
    assert list(data["info_stamp"]) == list(stamps) and list(data["info_frame_id"]) == [OPTICAL] * len(stamps)
    assert (data["info_size"] == SIZE).all()
    np.testing.assert_allclose(data["info_K"], np.tile(camera.K.reshape(-1), (len(stamps), 1)), atol=1e-9)
    np.testing.assert_allclose(data["info_P"].reshape(-1, 3, 4)[:, :, :3], data["info_K"].reshape(-1, 3, 3))
    assert not data["info_P"].reshape(-1, 3, 4)[:, :, 3].any() and not data["info_D"].any()
    assert list(data["info_distortion_model"]) == ["plumb_bob"] * len(stamps)


@pytest.mark.parametrize("real", REAL_BAGS)
def test_depth_of_a_real_recording_equals_predict(ros_master: dict[str, str], checkpoint: Path, tmp_path: Path,
                                                  real: Path) -> None:
    bag, rig, frames = real_bag(tmp_path, real)
    want = predicted(checkpoint, rig, frames, tmp_path / "predict")
    # flags and private parameters mixed: both are the node's parameters
    data, log, code = play(ros_master, tmp_path, ["--checkpoint", str(checkpoint), "--image-topic", fr.COLOR_TOPIC,
                                                   "--scan-topic", "right_scan", f"_rig:={rig}", "_preview:=true",
                                                   "_slop:=0.02"],
                           "lockstep", bag, [fr.COLOR_TOPIC, "right_scan"])
    assert code == 0, log
    sent = [f[0] for f in frames]
    assert list(data["sent"]) == sent and list(data["depth_stamp"]) == sent  # every frame, in order
    renderer_camera = predictor_from_checkpoint(checkpoint).renderer(read_rig(rig), rig).camera
    assert (renderer_camera.width, renderer_camera.height) == (SIZE[1], SIZE[0])
    check_published(data, want, renderer_camera)
    assert list(data["preview_stamp"]) == sent and list(data["preview_format"]) == ["jpeg"] * len(sent)
    assert (data["preview_size"] == SIZE).all()
    n = counts(log)
    assert (n["images"], n["scans"], n["pairs"], n["published"]) == (len(sent),) * 4
    assert n["stale"] == n["unpaired"] == n["uncalibrated"] == 0

