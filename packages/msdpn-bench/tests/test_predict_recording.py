"""``predict --bag`` on a robot's recording as robots record it (msdpn_data.testing.recorded): JPEG
through image_transport at 15 Hz, CameraInfo beside ``image_raw``, a real Hokuyo's 7.5 Hz scans.

The depth comes out at the camera's 480x640 with the camera's own CameraInfo, aligned to the
colour image (the renderer's resize undone: each pixel is the model's depth interpolated at the
point its centre maps to), or at the model's size with ``--output-size model``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.testing import untrained_checkpoint
from msdpn_data.cli import main as data_main
from msdpn_data.testing import bags as fr
from msdpn_data.testing import recorded as rr
from rosbags.highlevel import AnyReader

pytestmark = pytest.mark.usefixtures("one_thread")

EXCERPT = Path(__file__).resolve().parents[2] / "msdpn-data" / "tests" / "data" / fr.HOKUYO_EXCERPT
#: The model's size: a tenth of the camera's.
SIZE = (48, 64)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> rr.Recording:
    return rr.write_recording(tmp_path_factory.mktemp("bag") / "lab.bag", EXCERPT)


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return untrained_checkpoint(tmp_path_factory.mktemp("ckpt") / "m.safetensors", input_method="ref-d", size=SIZE)


def messages(path: Path, topic: str) -> list:
    with AnyReader([path]) as reader:
        return [reader.deserialize(raw, c.msgtype)
                for c, _, raw in reader.messages([c for c in reader.connections if c.topic == topic])]


def depth_of(msg) -> np.ndarray:  # noqa: ANN001
    assert msg.encoding == "32FC1"
    return np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), "<f4").reshape(msg.height, msg.width)


def bilinear_up(small: np.ndarray, factor: int) -> np.ndarray:
    """``small`` resized up by a whole ``factor`` the way the camera's pixel centres map onto it
    (``u -> (u + 0.5) / factor - 0.5``), bilinear, clamped at the edges: by hand, without OpenCV."""
    h, w = small.shape
    y = np.clip((np.arange(h * factor) + 0.5) / factor - 0.5, 0, h - 1)
    x = np.clip((np.arange(w * factor) + 0.5) / factor - 0.5, 0, w - 1)
    y0, x0 = np.minimum(y.astype(int), h - 2), np.minimum(x.astype(int), w - 2)
    fy, fx = (y - y0)[:, None], (x - x0)[None, :]
    s = small.astype(np.float64)
    top = s[y0][:, x0] * (1 - fx) + s[y0][:, x0 + 1] * fx
    bottom = s[y0 + 1][:, x0] * (1 - fx) + s[y0 + 1][:, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def test_depth_at_the_cameras_size_with_its_camera_info(recording: rr.Recording, model: Path,
                                                        tmp_path: Path) -> None:
    base = ["predict", "--checkpoint", str(model), "--bag", str(recording.path), "--image-topic", fr.COLOR_TOPIC,
            "--no-progress"]
    res = CliRunner().invoke(main, [*base, "--out", str(tmp_path / "camera.mcap")])
    assert res.exit_code == 0, res.output
    # the topic taken, and the pairing, said as convert says them; CameraInfo found without a flag
    assert f"lab: image topic {rr.COMPRESSED_TOPIC}: image_transport's compressed transport" in res.stderr
    assert f"lab: measured rates: {rr.COMPRESSED_TOPIC} 15 Hz, {fr.SCAN_TOPIC} 7.51 Hz" in res.stderr
    assert "images have no scan within 12.5 ms: --tolerance-ms" in res.stderr
    depths = [depth_of(m) for m in messages(tmp_path / "camera.mcap", "/msdpn/depth")]
    infos = messages(tmp_path / "camera.mcap", "/msdpn/camera_info")
    assert len(depths) == len(infos) > 10
    for d, info in zip(depths, infos, strict=True):
        assert d.shape == (480, 640) and np.isfinite(d).all()
        assert (info.height, info.width) == (480, 640)
        np.testing.assert_allclose(info.k.reshape(3, 3), rr.SCENE.K, rtol=1e-12)  # the camera's own K
        np.testing.assert_allclose(info.p.reshape(3, 4), np.c_[rr.SCENE.K, np.zeros(3)], rtol=1e-12)

    # --output-size model: the model's 48x64 and its camera (K resized by a tenth)
    res = CliRunner().invoke(main, [*base, "--output-size", "model", "--out", str(tmp_path / "model.mcap")])
    assert res.exit_code == 0, res.output
    small = [depth_of(m) for m in messages(tmp_path / "model.mcap", "/msdpn/depth")]
    info = messages(tmp_path / "model.mcap", "/msdpn/camera_info")[0]
    assert small[0].shape == SIZE and (info.height, info.width) == SIZE
    k = rr.SCENE.K
    np.testing.assert_allclose(info.k.reshape(3, 3), [[k[0, 0] / 10, 0, (k[0, 2] + 0.5) / 10 - 0.5],
                                                       [0, k[1, 1] / 10, (k[1, 2] + 0.5) / 10 - 0.5], [0, 0, 1]])
    # aligned: each camera pixel is the model's depth at the point its centre maps to
    for d, s in zip(depths, small, strict=True):
        np.testing.assert_allclose(d, bilinear_up(s, 10), rtol=0, atol=2e-5)


def test_the_clocks_agree_with_convert(recording: rr.Recording, model: Path, tmp_path: Path, one_line_error) -> None:
    bench = CliRunner().invoke(main, ["predict", "--checkpoint", str(model), "--bag", str(recording.path),
                                      "--image-topic", fr.COLOR_TOPIC, "--clock", "bag", "--out",
                                      str(tmp_path / "d.mcap"), "--no-progress"])
    one_line_error(bench, f"header stamps lead the bag's record times by {recording.scan_lag:.3g} s on "
                          f"{fr.SCAN_TOPIC}", "use --clock header")
    data = CliRunner().invoke(data_main, ["convert", "rosbag", str(recording.path), "--image-topic", fr.COLOR_TOPIC,
                                          "--scan-topic", fr.SCAN_TOPIC, "--clock", "bag",
                                          "--out", str(tmp_path / "s.h5")])
    assert data.exit_code == 1 and data.stderr == bench.stderr  # the same line, word for word
    assert not list(tmp_path.glob("d.mcap*")) and not list(tmp_path.glob("s.h5*"))
