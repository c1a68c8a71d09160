import numpy as np
import pytest
from msdpn_core.calibration import read_camera_info_yaml
from msdpn_core.errors import CalibrationError

# What camera_calibration writes (ost.yaml).
CALIBRATION_FILE = """\
image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [615.3, 0.5, 320.1, 0, 615.7, 241.2, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.1, -0.2, 0.001, 0.002, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [610.0, 0, 321.0, 0, 0, 612.0, 240.0, 0, 0, 0, 1, 0]
"""

# What `ros2 topic echo --once /camera/color/camera_info` prints.
MESSAGE_DUMP = """\
header:
  stamp:
    sec: 1690000000
    nanosec: 12
  frame_id: camera_color_optical_frame
height: 480
width: 848
distortion_model: plumb_bob
d:
- 0.0
- 0.0
- 0.0
- 0.0
- 0.0
k:
- 615.0
- 0.0
- 424.5
- 0.0
- 615.5
- 239.5
- 0.0
- 0.0
- 1.0
r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
p: [615.0, 0.0, 424.5, 0.0, 0.0, 615.5, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
binning_x: 0
binning_y: 0
roi:
  x_offset: 0
  y_offset: 0
  height: 0
  width: 0
  do_rectify: false
---
"""


def _write(tmp_path, text, name="camera.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_calibration_file(tmp_path):
    cam = read_camera_info_yaml(_write(tmp_path, CALIBRATION_FILE))
    assert (cam.width, cam.height) == (640, 480)
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.skew) == (615.3, 615.7, 320.1, 241.2, 0.5)
    rect = read_camera_info_yaml(_write(tmp_path, CALIBRATION_FILE), rectified=True)
    assert (rect.fx, rect.fy, rect.cx, rect.cy, rect.skew) == (610.0, 612.0, 321.0, 240.0, 0.0)


def test_message_dump_ros2_and_ros1(tmp_path):
    cam = read_camera_info_yaml(_write(tmp_path, MESSAGE_DUMP))
    assert (cam.width, cam.height, cam.fx, cam.cy) == (848, 480, 615.0, 239.5)
    ros1 = MESSAGE_DUMP.replace("\nk:", "\nK:").replace("\np:", "\nP:").replace("\nd:", "\nD:")
    cam1 = read_camera_info_yaml(_write(tmp_path, ros1, "ros1.yaml"))
    np.testing.assert_array_equal(cam1.K, cam.K)


def test_projection_matrix_is_optional(tmp_path):
    text = CALIBRATION_FILE[: CALIBRATION_FILE.index("projection_matrix")]
    cam = read_camera_info_yaml(_write(tmp_path, text))
    assert cam.fx == 615.3
    with pytest.raises(
        CalibrationError, match=r"\[projection_matrix\]: missing key; rectified=True"
    ):
        read_camera_info_yaml(_write(tmp_path, text), rectified=True)


CORPUS = [
    (
        "missing key",
        CALIBRATION_FILE.replace("image_height: 480\n", ""),
        r"\[image_height\]: missing key",
    ),
    (
        "missing matrix",
        CALIBRATION_FILE.replace("camera_matrix:", "camera_matrx:"),
        r"\[camera_matrix\]: missing key",
    ),
    (
        "wrong count",
        CALIBRATION_FILE.replace("320.1, 0, 615.7", "320.1, 615.7"),
        r"\[camera_matrix.data\]: expected 9 numbers, got 8",
    ),
    (
        "wrong rows",
        CALIBRATION_FILE.replace("  rows: 3\n  cols: 4", "  rows: 4\n  cols: 4"),
        r"\[projection_matrix.rows\]: expected rows: 3, got 4",
    ),
    (
        "non-numeric",
        CALIBRATION_FILE.replace("615.3", "fx"),
        r"\[camera_matrix.data\]: expected 9 numbers, found non-numeric 'fx'",
    ),
    (
        "bad size",
        CALIBRATION_FILE.replace("image_width: 640", "image_width: 640.5"),
        r"\[image_width\]: expected a positive whole number of pixels",
    ),
    (
        "not upper triangular",
        CALIBRATION_FILE.replace("0, 615.7", "3, 615.7"),
        r"\[camera_matrix\]: intrinsic matrix must be upper triangular",
    ),
    (
        "bad projection",
        CALIBRATION_FILE.replace("610.0, 0, 321.0", "-610.0, 0, 321.0"),
        r"\[projection_matrix\]: focal lengths must be positive",
    ),
    (
        "truncated",
        CALIBRATION_FILE[: CALIBRATION_FILE.index("data: [615.3") + 20],
        r"\[line 7\]: invalid YAML",
    ),
    ("not a mapping", "- 1\n- 2\n", r"expected a YAML mapping at the top level, got list"),
    ("bad YAML", "image_width: 640\n  image_height: 480\n", r"\[line 2\]: invalid YAML"),
    ("empty", "", r": file is empty"),
]


@pytest.mark.parametrize("case, text, message", CORPUS, ids=[c[0] for c in CORPUS])
def test_malformed_corpus(tmp_path, case, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(CalibrationError, match=message) as info:
        read_camera_info_yaml(path)
    assert str(info.value).startswith(str(path))


def test_missing_file(tmp_path):
    with pytest.raises(CalibrationError, match=r"camera.yaml: file not found"):
        read_camera_info_yaml(tmp_path / "camera.yaml")


def test_a_recursive_alias_is_refused_naming_the_key(tmp_path):
    path = tmp_path / "camera.yaml"
    path.write_text(CALIBRATION_FILE.replace("data: [615.3, 0.5, 320.1, 0, 615.7, 241.2, 0, 0, 1]",
                                             "data: &d [615.3, *d]"))
    with pytest.raises(CalibrationError, match=r"camera\.yaml.*\[camera_matrix.data\]: a recursive YAML alias"):
        read_camera_info_yaml(path)
