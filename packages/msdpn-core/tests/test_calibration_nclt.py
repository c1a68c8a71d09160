import numpy as np
import pytest
from msdpn_core.calibration import (
    HOKUYO_4M_TO_BODY,
    HOKUYO_30M_TO_BODY,
    LB3_TO_BODY,
    VELODYNE_TO_BODY,
    X_BODY_LB3,
    X_BODY_VELODYNE,
    read_nclt_camera_calibration,
)
from msdpn_core.errors import CalibrationError

# cam_params/K_cam5.csv and x_lb3_c5.csv, in the dataset's format.
K_CAM5 = (
    "399.433184,0.000000,826.361952\n0.000000,399.433184,621.668624\n0.000000,0.000000,1.000000\n"
)
X_LB3_C5 = "0.041862,-0.001905,-0.000212,160.868615,89.914152,160.619894\n"


def _ssc_matrix(x, y, z, roll, pitch, yaw) -> np.ndarray:
    """The devkit's ssc_to_homo, written out: R = Rz(yaw) Ry(pitch) Rx(roll), degrees."""
    r, p, h = np.deg2rad([roll, pitch, yaw])
    cr, sr, cp, sp, ch, sh = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(h), np.sin(h)
    m = np.eye(4)
    m[:3, :3] = [
        [ch * cp, -sh * cr + ch * sp * sr, sh * sr + ch * sp * cr],
        [sh * cp, ch * cr + sh * sp * sr, -ch * sr + sh * sp * cr],
        [-sp, cp * sr, cp * cr],
    ]
    m[:3, 3] = [x, y, z]
    return m


@pytest.fixture
def files(tmp_path):
    k, x = tmp_path / "K_cam5.csv", tmp_path / "x_lb3_c5.csv"
    k.write_text(K_CAM5)
    x.write_text(X_LB3_C5)
    return k, x


def test_reads_intrinsics_and_pose(files):
    calib = read_nclt_camera_calibration(*files)
    cam = calib.camera()
    assert (cam.width, cam.height) == (1616, 1232)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (399.433184, 399.433184, 826.361952, 621.668624)
    assert calib.camera(808, 616).width == 808
    np.testing.assert_allclose(
        calib.camera_to_lb3.matrix, _ssc_matrix(*np.loadtxt(files[1], delimiter=",")), atol=1e-15
    )


def test_velodyne_to_camera_matches_the_devkit_chain(files):
    calib = read_nclt_camera_calibration(*files)
    t_lb3_c = _ssc_matrix(0.041862, -0.001905, -0.000212, 160.868615, 89.914152, 160.619894)
    t_body_lb3 = _ssc_matrix(0.035, 0.002, -1.23, -179.93, -0.23, 0.50)
    t_body_vel = _ssc_matrix(0.002, -0.004, -0.957, 0.807, 0.166, -90.703)
    # project_vel_to_cam.py: T_c_body = inv(T_lb3_c) @ inv(T_body_lb3), applied to body-frame hits
    t_c_body = np.linalg.inv(t_lb3_c) @ np.linalg.inv(t_body_lb3)
    np.testing.assert_allclose(calib.body_to_camera.matrix, t_c_body, atol=1e-12)
    np.testing.assert_allclose(calib.velodyne_to_camera.matrix, t_c_body @ t_body_vel, atol=1e-12)
    np.testing.assert_allclose(
        calib.sensor_to_camera(LB3_TO_BODY).matrix, np.linalg.inv(t_lb3_c), atol=1e-12
    )


def test_body_constants():
    assert X_BODY_LB3 == (0.035, 0.002, -1.23, -179.93, -0.23, 0.50)
    assert X_BODY_VELODYNE == (0.002, -0.004, -0.957, 0.807, 0.166, -90.703)
    np.testing.assert_allclose(LB3_TO_BODY.matrix, _ssc_matrix(*X_BODY_LB3), atol=1e-15)
    np.testing.assert_allclose(VELODYNE_TO_BODY.matrix, _ssc_matrix(*X_BODY_VELODYNE), atol=1e-15)
    # the Velodyne sits ~0.96 m above the body origin (body z points down)
    assert VELODYNE_TO_BODY.translation[2] == -0.957


def test_hokuyo_constants_are_upright_forward_lasers():
    # UTM-30LX: laser forward -> body forward, laser left -> body left (-y), up -> body up (-z)
    np.testing.assert_allclose(
        HOKUYO_30M_TO_BODY.apply_direction(np.eye(3)), np.diag([1.0, -1.0, -1.0]), atol=1e-15
    )
    np.testing.assert_array_equal(HOKUYO_30M_TO_BODY.translation, [0.28, 0.0, -0.44])
    # URG-04LX: its forward beam points 40 degrees below the horizon (body z is down)
    forward = HOKUYO_4M_TO_BODY.apply_direction([1.0, 0.0, 0.0])
    np.testing.assert_allclose(
        forward, [np.cos(np.deg2rad(40)), 0.0, np.sin(np.deg2rad(40))], atol=1e-15
    )
    np.testing.assert_allclose(
        HOKUYO_4M_TO_BODY.apply_direction([0.0, 1.0, 0.0]), [0, -1, 0], atol=1e-15
    )
    assert VELODYNE_TO_BODY.translation[2] < HOKUYO_30M_TO_BODY.translation[2] < 0  # both above


def test_space_separated_and_one_line_matrix_are_accepted(tmp_path):
    k, x = tmp_path / "k.csv", tmp_path / "x.csv"
    k.write_text("399.4 0 826.3 0 399.4 621.6 0 0 1")
    x.write_text("0 0 0\n0 0 90\n")
    calib = read_nclt_camera_calibration(k, x)
    assert calib.camera().cx == 826.3
    np.testing.assert_allclose(calib.camera_to_lb3.apply([1.0, 0, 0]), [0, 1, 0], atol=1e-15)


K_CORPUS = [
    (
        "wrong count",
        "399.4,0,826.3\n0,399.4,621.6\n0,0\n",
        r"\[line 3\]: expected 3 numbers per row",
    ),
    (
        "non-numeric",
        "399.4,0,826.3\n0,f,621.6\n0,0,1\n",
        r"\[line 2\]: expected some numbers, found non-numeric 'f'",
    ),
    ("truncated", "399.4,0,826.3\n0,399.4,6", r"\[lines 1-2\]: expected 9 numbers \(3x3\), got 6"),
    (
        "not upper triangular",
        "399.4,0,826.3\n5,399.4,621.6\n0,0,1\n",
        r"\[K\]: intrinsic matrix must be upper triangular",
    ),
    (
        "negative focal length",
        "-399.4,0,826.3\n0,399.4,621.6\n0,0,1\n",
        r"\[K\]: focal lengths must be positive",
    ),
    ("empty", "", r": file is empty"),
]


@pytest.mark.parametrize("case, text, message", K_CORPUS, ids=[c[0] for c in K_CORPUS])
def test_k_malformed_corpus(files, case, text, message):
    k, x = files
    k.write_text(text)
    with pytest.raises(CalibrationError, match=message) as info:
        read_nclt_camera_calibration(k, x)
    assert str(info.value).startswith(str(k))


X_CORPUS = [
    ("wrong count", "0.04,-0.001,0,160.8,89.9\n", r"\[line 1\]: expected 6 numbers \(1x6\), got 5"),
    (
        "non-numeric",
        "0.04,-0.001,0,160.8,89.9,yaw\n",
        r"\[line 1\]: expected some numbers, found non-numeric 'yaw'",
    ),
    ("nan", "0.04,-0.001,0,160.8,89.9,nan\n", r"\[line 1\]: expected finite numbers"),
    ("truncated", "0.04,-0.001,0,16", r"expected 6 numbers \(1x6\), got 4"),
    ("empty", "\n", r": file is empty"),
]


@pytest.mark.parametrize("case, text, message", X_CORPUS, ids=[c[0] for c in X_CORPUS])
def test_x_malformed_corpus(files, case, text, message):
    k, x = files
    x.write_text(text)
    with pytest.raises(CalibrationError, match=message) as info:
        read_nclt_camera_calibration(k, x)
    assert str(info.value).startswith(str(x))


def test_missing_files(files, tmp_path):
    k, x = files
    with pytest.raises(CalibrationError, match=r"K_cam9.csv: file not found"):
        read_nclt_camera_calibration(tmp_path / "K_cam9.csv", x)
    with pytest.raises(CalibrationError, match=r"x_lb3_c9.csv: file not found"):
        read_nclt_camera_calibration(k, tmp_path / "x_lb3_c9.csv")
