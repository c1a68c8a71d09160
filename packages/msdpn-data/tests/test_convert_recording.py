"""``convert rosbag`` on a robot's recording as robots record it (msdpn_data.testing.recorded):
JPEG colour through image_transport at 15 Hz, compressedDepth, CameraInfo beside ``image_raw``,
and a real Hokuyo's 7.5 Hz scans whose header stamps lead the bag's record times by 0.61 s."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.store import open_store
from msdpn_data.testing import bags as fr
from msdpn_data.testing import recorded as rr
from msdpn_test_helpers.real import shared_data_dir

EXCERPT = Path(__file__).parent / "data" / fr.HOKUYO_EXCERPT
_SHARED = shared_data_dir(Path(__file__))
REAL = [pytest.param(EXCERPT, id="committed-24-scans"),
        pytest.param(_SHARED / fr.REAL_HOKUYO if _SHARED else None, id="shared-243-scans",
                     marks=pytest.mark.skipif(_SHARED is None, reason="no shared real data folder"))]


def convert(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, ["convert", "rosbag", *args, "--no-progress"])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.output


def nearest_ms(images: np.ndarray, scans: np.ndarray) -> np.ndarray:
    """Each image's offset to its nearest scan, milliseconds, by brute force."""
    return np.abs(images[:, None] - scans[None, :]).min(axis=1) * 1e-6


@pytest.mark.parametrize("real", REAL)
def test_the_preset_converts_a_robots_recording_and_says_what_it_found(tmp_path: Path, real: Path) -> None:
    rec = rr.write_recording(tmp_path / "lab.bag", real)
    out = tmp_path / "lab.h5"
    code, text = convert(str(rec.path), "--preset", "realsense-hokuyo", "--out", str(out))
    assert code == 0, text
    # the preset's topics found through image_transport, and said so
    assert (f"lab: image topic {rr.COMPRESSED_TOPIC}: image_transport's compressed transport of "
            f"{fr.COLOR_TOPIC}, which is not there") in text
    assert f"lab: depth topic {rr.COMPRESSED_DEPTH_TOPIC}: image_transport's compressedDepth transport" in text
    # both rates, measured
    image_hz = 1e9 / np.median(np.diff(rec.image_stamps))
    scan_hz = 1e9 / np.median(np.diff(rec.scan_stamps))
    assert round(image_hz, 1) == 15.0 and round(scan_hz, 1) == 7.5
    assert (f"lab: measured rates: {rr.COMPRESSED_TOPIC} {image_hz:.3g} Hz, {fr.SCAN_TOPIC} {scan_hz:.3g} Hz, "
            f"{rr.COMPRESSED_DEPTH_TOPIC} {image_hz:.3g} Hz") in text
    # a 15 Hz camera beside a 7.5 Hz laser: at least every other image is further than 12.5 ms
    # from every scan (all but a few, as the two clocks drift apart over the whole recording),
    # left out with the tolerance that pairs them and what it means for a moving robot
    offsets = nearest_ms(rec.image_stamps, rec.scan_stamps)
    left_out = offsets > 12.5
    assert 0.45 < left_out.mean() < 0.9 and offsets.max() < 1e3 / scan_hz / 2 + 1
    med, p95 = np.percentile(offsets, [50, 95])
    assert f"lab: image-to-scan offset median {med:.2f} ms, p95 {p95:.2f} ms (--tolerance-ms 12.5)" in text
    need = math.ceil(offsets[left_out].max() * 10) / 10
    turn = 30 * need / 1000
    pixels = rr.SCENE.K[0, 0] * math.tan(math.radians(turn))
    assert (f"lab: {left_out.sum()} of {offsets.size} images have no scan within 12.5 ms: --tolerance-ms {need:g} "
            f"pairs them (in {need:.3g} ms a robot moves {0.5 * need:.0f} mm at 0.5 m/s and turns {turn:.2g} deg "
            f"at 30 deg/s, {pixels:.0f} px across this camera)") in text
    assert f"frames written: {(~left_out).sum()}" in text and f"{left_out.sum()}  no scan within 12.5 ms" in text
    with open_store(out) as store:
        frame = store[0]
        np.testing.assert_allclose(frame.camera.K, rr.SCENE.K)  # CameraInfo beside image_raw, found
        assert frame.rgb.shape == (480, 640, 3) and np.abs(frame.rgb.astype(int) - rr.SCENE.rgb(0)).mean() < 12
        np.testing.assert_allclose(frame.depth, np.rint(rr.SCENE.wall_depth() * 1000) / 1000, atol=1e-6)
        np.testing.assert_allclose(frame.laser_to_camera.matrix, fr.laser_to_optical(), atol=1e-9)
        assert frame.key == f"{rec.image_stamps[0]:019d}"
    if real is not EXCERPT:
        return
    # the tolerance the summary gave pairs every image
    code, text = convert(str(rec.path), "--preset", "realsense-hokuyo", "--out", str(tmp_path / "all.h5"),
                         "--tolerance-ms", f"{need:g}")
    assert code == 0 and f"frames written: {offsets.size}" in text and "frames skipped: 0" in text, text
    assert "images have no scan within" not in text


@pytest.mark.parametrize("real", REAL)
def test_the_bags_clock_pairs_nothing_exits_1_with_the_offset_and_leaves_no_store(tmp_path: Path, real: Path,
                                                                                  one_line_error) -> None:
    rec = rr.write_recording(tmp_path / "lab.bag", real)
    out = tmp_path / "lab.h5"
    result = CliRunner().invoke(main, ["convert", "rosbag", str(rec.path), "--preset", "realsense-hokuyo",
                                       "--clock", "bag", "--out", str(out), "--no-progress"])
    assert 0.6 < rec.scan_lag < 0.62  # the recording's own: its scans' stamps lead their record times
    paired = int((nearest_ms(rec.image_stamps, rec.scan_stamps) <= 12.5).sum())
    one_line_error(result, f"none of the {rec.image_stamps.size} images of {rr.COMPRESSED_TOPIC} has a scan of "
                           f"{fr.SCAN_TOPIC} within 12.5 ms on the bag's record times",
                   f"header stamps lead the bag's record times by {rec.scan_lag:.3g} s on {fr.SCAN_TOPIC} and "
                   f"trail them by {rr.RECORD_DELAY:.3g} s on {rr.COMPRESSED_TOPIC}; use --clock header "
                   f"({paired} of {rec.image_stamps.size} images pair on its times)")
    assert not list(tmp_path.glob("lab.h5*"))


def test_a_missing_topic_names_the_real_message_types(tmp_path: Path, one_line_error) -> None:
    rec = rr.write_recording(tmp_path / "lab.bag", EXCERPT)
    result = CliRunner().invoke(main, ["convert", "rosbag", str(rec.path), "--image-topic", "/camera/infra1/image_raw",
                                       "--out", str(tmp_path / "x.h5")])
    one_line_error(result, "topic /camera/infra1/image_raw is not in the bag (--image-topic); topics of type "
                           "sensor_msgs/Image or sensor_msgs/CompressedImage: "
                           f"{rr.COMPRESSED_DEPTH_TOPIC} (sensor_msgs/CompressedImage), "
                           f"{rr.COMPRESSED_TOPIC} (sensor_msgs/CompressedImage)")
    result = CliRunner().invoke(main, ["convert", "rosbag", str(rec.path), "--image-topic", fr.SCAN_TOPIC,
                                       "--out", str(tmp_path / "x.h5")])
    one_line_error(result, f"topic {fr.SCAN_TOPIC} is sensor_msgs/LaserScan, expected sensor_msgs/Image or "
                           "sensor_msgs/CompressedImage (--image-topic)")
    # a compressed topic given as such finds its CameraInfo beside image_raw, not beside itself
    code, text = convert(str(rec.path), "--image-topic", rr.COMPRESSED_TOPIC, "--out", str(tmp_path / "c.h5"))
    assert code == 0, text
    with open_store(tmp_path / "c.h5") as store:
        assert store.sequences["lab"].provenance["camera_info_topic"] == fr.INFO_TOPIC


def test_info_says_whether_the_scan_rows_drift_between_frames(tmp_path: Path) -> None:
    """The real scans' rows through the right transform spread by the room's depth alone; with
    the laser put a metre too low they drift past the threshold, 10 % of the image height."""
    from msdpn_core.calibration import LaserSpec, Rig, write_rig
    from msdpn_core.camera import PinholeCamera
    from msdpn_core.projection import project_scan
    from msdpn_core.transform import RigidTransform

    rec = rr.write_recording(tmp_path / "lab.bag", EXCERPT)
    good = tmp_path / "good.h5"
    assert convert(str(rec.path), "--preset", "realsense-hokuyo", "--tolerance-ms", "70", "--out", str(good))[0] == 0
    with open_store(good) as store:
        first = store[0].scan
        scans = [f.scan for f in store]
    camera = PinholeCamera.from_matrix(rr.SCENE.K, 640, 480)
    low = np.eye(4)
    low[2, 3] = -1.0  # the laser frame's origin a metre below where it is
    wrong = RigidTransform.from_matrix(fr.laser_to_optical() @ low)
    laser = LaserSpec(first.angle_min, first.angle_increment, len(first.ranges), first.range_min, first.range_max)
    write_rig(tmp_path / "low.yaml", Rig(camera, wrong, laser))
    bad = tmp_path / "bad.h5"
    assert convert(str(rec.path), "--preset", "realsense-hokuyo", "--tolerance-ms", "70", "--rig",
                   str(tmp_path / "low.yaml"), "--out", str(bad))[0] == 0

    def spread(transform: RigidTransform) -> float:  # of the frames with beams in the image
        hits = [project_scan(s, camera, transform) for s in scans]
        return float(np.std([h.v.min() for h in hits if len(h)]))

    right = RigidTransform.from_matrix(fr.laser_to_optical())
    for store, want in ((good, f"extrinsics: consistent (the rows spread {spread(right):.1f} px between frames, "
                               "within 48.0 px, 10 % of the height)"),
                        (bad, f"extrinsics: drifts by {spread(wrong):.1f} px between frames (over 48.0 px, 10 % of "
                              "the height): check the extrinsics")):
        result = CliRunner().invoke(main, ["info", str(store)])
        assert result.exit_code == 0 and want in result.output, result.output
    assert spread(right) < 48 < spread(wrong)
