import numpy as np
import pytest
from msdpn_core.calibration import read_kitti_odometry_calibration, read_kitti_raw_calibration
from msdpn_core.errors import CalibrationError

# KITTI odometry sequence 00, byte for byte in the dataset's format.
ODOMETRY = """\
P0: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 0.000000000000e+00 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00
P1: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.861448000000e+02 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00
P2: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 4.538225000000e+01 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 -1.130887000000e-01 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 3.779761000000e-03
P3: 7.188560000000e+02 0.000000000000e+00 6.071928000000e+02 -3.372877000000e+02 0.000000000000e+00 7.188560000000e+02 1.852157000000e+02 2.369057000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 4.915215000000e-03
Tr: 4.276802385584e-04 -9.999672484946e-01 -8.084491683471e-03 -1.198459927713e-02 -7.210626507497e-03 8.081198471645e-03 -9.999413164504e-01 -5.403984729748e-02 9.999738645903e-01 4.859485810390e-04 -7.206933692422e-03 -2.921968648686e-01
"""

# KITTI raw 2011_09_26, in the dataset's format (unknown keys included on purpose).
CAM_TO_CAM = """\
calib_time: 09-Jan-2012 13:57:47
corner_dist: 9.950000e-02
S_00: 1.392000e+03 5.120000e+02
K_00: 9.842439e+02 0.000000e+00 6.900000e+02 0.000000e+00 9.808141e+02 2.331966e+02 0.000000e+00 0.000000e+00 1.000000e+00
D_00: -3.728755e-01 2.037299e-01 2.219027e-03 1.383707e-03 -7.233722e-02
R_00: 1.000000e+00 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00
T_00: 2.573699e-16 -1.059758e-16 1.614870e-16
S_rect_00: 1.242000e+03 3.750000e+02
R_rect_00: 9.999239e-01 9.837760e-03 -7.445048e-03 -9.869795e-03 9.999421e-01 -4.278459e-03 7.402527e-03 4.351614e-03 9.999631e-01
P_rect_00: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
S_rect_01: 1.242000e+03 3.750000e+02
P_rect_01: 7.215377e+02 0.000000e+00 6.095593e+02 -3.875744e+02 0.000000e+00 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00
S_rect_02: 1.242000e+03 3.750000e+02
P_rect_02: 7.215377e+02 0.000000e+00 6.095593e+02 4.485728e+01 0.000000e+00 7.215377e+02 1.728540e+02 2.163791e-01 0.000000e+00 0.000000e+00 1.000000e+00 2.745884e-03
S_rect_03: 1.242000e+03 3.750000e+02
P_rect_03: 7.215377e+02 0.000000e+00 6.095593e+02 -3.395242e+02 0.000000e+00 7.215377e+02 1.728540e+02 2.199936e+00 0.000000e+00 0.000000e+00 1.000000e+00 2.729905e-03
"""

VELO_TO_CAM = """\
calib_time: 15-Mar-2012 11:37:16
R: 7.533745e-03 -9.999714e-01 -6.166020e-04 1.480249e-02 7.280733e-04 -9.998902e-01 9.998621e-01 7.523790e-03 1.480755e-02
T: -4.069766e-03 -7.631618e-02 -2.717806e-01
delta_f: 0.000000e+00 0.000000e+00
delta_c: 0.000000e+00 0.000000e+00
"""


def _points() -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.stack([rng.uniform(2, 40, 30), rng.uniform(-10, 10, 30), rng.uniform(-2, 1, 30)], 1)


def _homogeneous(p: np.ndarray) -> np.ndarray:
    return np.c_[p, np.ones(len(p))].T


@pytest.fixture
def odometry(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text(ODOMETRY)
    return path


@pytest.fixture
def raw(tmp_path):
    cc, vc = tmp_path / "calib_cam_to_cam.txt", tmp_path / "calib_velo_to_cam.txt"
    cc.write_text(CAM_TO_CAM)
    vc.write_text(VELO_TO_CAM)
    return cc, vc


@pytest.mark.parametrize("index", [0, 1, 2, 3])
def test_odometry_reproduces_p_times_tr(odometry, index):
    calib = read_kitti_odometry_calibration(odometry)
    cam = calib.camera(index, 1241, 376)
    assert (cam.width, cam.height) == (1241, 376)
    p = _points()
    ours = cam.K @ calib.velo_to_camera(index).apply(p).T
    theirs = calib.projections[f"P{index}"] @ calib.velo_to_cam0.matrix @ _homogeneous(p)
    np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-9)


def test_odometry_values(odometry):
    calib = read_kitti_odometry_calibration(odometry)
    assert sorted(calib.projections) == ["P0", "P1", "P2", "P3"]
    assert calib.projections["P2"].shape == (3, 4)
    cam = calib.camera(2, 1241, 376)
    assert (cam.fx, cam.cx, cam.cy) == (718.856, 607.1928, 185.2157)
    np.testing.assert_allclose(
        calib.velo_to_cam0.translation,
        [-1.198459927713e-02, -5.403984729748e-02, -2.921968648686e-01],
    )
    # the baseline of P1: -386.1448 / 718.856 = -0.537 m along x
    np.testing.assert_allclose(
        calib.velo_to_camera(1).translation - calib.velo_to_cam0.translation,
        [-386.1448 / 718.856, 0, 0],
        atol=1e-12,
    )
    with pytest.raises(KeyError):
        calib.camera(4, 10, 10)


@pytest.mark.parametrize("index", [0, 1, 2, 3])
def test_raw_reproduces_p_rect_r_rect_rt(raw, index):
    calib = read_kitti_raw_calibration(*raw)
    cam = calib.camera(index)
    assert (cam.width, cam.height) == (1242, 375)  # from S_rect_0i
    p = _points()
    r_rect = np.eye(4)
    r_rect[:3, :3] = calib.rect_00.rotation
    rt = calib.velo_to_cam0_unrect.matrix
    theirs = calib.projections[f"P_rect_0{index}"] @ r_rect @ rt @ _homogeneous(p)
    ours = cam.K @ calib.velo_to_camera(index).apply(p).T
    np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-9)


def test_raw_values_and_explicit_size(raw):
    calib = read_kitti_raw_calibration(*raw)
    np.testing.assert_array_equal(
        calib.velo_to_cam0_unrect.translation, [-4.069766e-03, -7.631618e-02, -2.717806e-01]
    )
    assert calib.camera(2, 608, 184).width == 608
    assert calib.image_sizes["S_rect_02"] == (1242, 375)


def test_raw_without_optional_keys(tmp_path):
    cc, vc = tmp_path / "cc.txt", tmp_path / "vc.txt"
    keep = ("R_rect_00", "P_rect_00")
    cc.write_text(
        "".join(line + "\n" for line in CAM_TO_CAM.splitlines() if line.split(":")[0] in keep)
    )
    vc.write_text(VELO_TO_CAM)
    calib = read_kitti_raw_calibration(cc, vc)
    assert list(calib.projections) == ["P_rect_00"]
    with pytest.raises(CalibrationError, match=r"\[S_rect_00\]"):
        calib.camera(0)
    assert calib.camera(0, 100, 50).height == 50


def _replace_line(text: str, key: str, new: str | None) -> str:
    lines = text.splitlines()
    out = [new if line.startswith(key + ":") else line for line in lines]
    return "\n".join(x for x in out if x is not None) + "\n"


def _scaled_first_row(text: str, key: str, factor: float) -> str:
    line = next(x for x in text.splitlines() if x.startswith(key + ":"))
    values = [float(v) for v in line.split(":")[1].split()]
    values[:3] = [v * factor for v in values[:3]]
    return _replace_line(text, key, f"{key}: " + " ".join(f"{v:.12e}" for v in values))


ODOMETRY_CORPUS = [
    (
        "missing key",
        _replace_line(ODOMETRY, "Tr", None),
        r"\[Tr\]: missing key; expected 12 numbers",
    ),
    (
        "wrong count",
        _replace_line(ODOMETRY, "P2", "P2: 1 0 0 0 0 1 0 0 0 0 1"),
        r"\[P2, line 3\]: expected 12 numbers, got 11",
    ),
    (
        "non-numeric",
        _replace_line(ODOMETRY, "P1", "P1: 1 0 0 0 0 1 0 0 0 0 one 0"),
        r"\[P1, line 2\]: expected 12 numbers, found non-numeric 'one'",
    ),
    (
        "non-orthonormal",
        _scaled_first_row(ODOMETRY, "Tr", 1.01),
        r"\[Tr, line 5\]: rotation is not orthonormal",
    ),
    ("reflection", _scaled_first_row(ODOMETRY, "Tr", -1.0), r"\[Tr, line 5\]: rotation has det"),
    (
        "not a projection",
        _replace_line(ODOMETRY, "P0", "P0: 1 0 0 0 1 1 0 0 0 0 1 0"),
        r"\[P0, line 1\]: intrinsic matrix must be upper triangular",
    ),
    (
        "truncated",
        ODOMETRY[: ODOMETRY.index("Tr:") + 60],
        r"\[Tr, line 5\]: expected 12 numbers, found non-numeric '-8.084491683471e-'",
    ),
    ("truncated before Tr", ODOMETRY[: ODOMETRY.index("Tr:")], r"\[Tr\]: missing key"),
    ("no colon", "P0 7.1 0 0\n" + ODOMETRY, r"\[line 1\]: expected 'KEY: numbers'"),
    (
        "duplicate",
        ODOMETRY + ODOMETRY.splitlines()[0] + "\n",
        r"\[P0, line 6\]: duplicate key \(first on line 1\)",
    ),
    (
        "nan",
        _replace_line(ODOMETRY, "P3", "P3: 1 0 0 0 0 1 0 0 0 0 1 nan"),
        r"\[P3, line 4\]: expected finite",
    ),
    ("empty", "", r": file is empty"),
    ("blank", "\n  \n", r": file is empty"),
]


@pytest.mark.parametrize(
    "case, text, message", ODOMETRY_CORPUS, ids=[c[0] for c in ODOMETRY_CORPUS]
)
def test_odometry_malformed_corpus(tmp_path, case, text, message):
    path = tmp_path / "calib.txt"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=message) as info:
        read_kitti_odometry_calibration(path)
    assert str(info.value).startswith(str(path))
    assert info.value.path == path


def test_odometry_missing_file(tmp_path):
    path = tmp_path / "nope" / "calib.txt"
    with pytest.raises(CalibrationError, match="file not found") as info:
        read_kitti_odometry_calibration(path)
    assert str(path) in str(info.value)


def test_odometry_binary_file(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_bytes(b"\xff\xfe\x00P0: 1")
    with pytest.raises(CalibrationError, match="not a UTF-8 text file"):
        read_kitti_odometry_calibration(path)


RAW_CORPUS = [
    (
        "cam_to_cam",
        "missing key",
        _replace_line(CAM_TO_CAM, "R_rect_00", None),
        r"\[R_rect_00\]: missing key; expected 9",
    ),
    (
        "cam_to_cam",
        "wrong count",
        _replace_line(CAM_TO_CAM, "P_rect_02", "P_rect_02: 1 2 3"),
        r"\[P_rect_02, line 14\]: expected 12 numbers, got 3",
    ),
    (
        "cam_to_cam",
        "non-numeric",
        _replace_line(CAM_TO_CAM, "S_rect_02", "S_rect_02: 1242 x"),
        r"\[S_rect_02, line 13\]: expected 2 numbers, found non-numeric 'x'",
    ),
    (
        "cam_to_cam",
        "bad size",
        _replace_line(CAM_TO_CAM, "S_rect_01", "S_rect_01: 1242.5 375"),
        r"\[S_rect_01, line 11\]: expected a positive whole image size",
    ),
    (
        "cam_to_cam",
        "non-orthonormal",
        _scaled_first_row(CAM_TO_CAM, "R_rect_00", 1.1),
        r"\[R_rect_00, line 9\]: rotation is not orthonormal",
    ),
    (
        "cam_to_cam",
        "truncated",
        CAM_TO_CAM[: CAM_TO_CAM.index("P_rect_02:") + 37],
        r"\[P_rect_02, line 14\]: expected 12 numbers, got 2",
    ),
    ("cam_to_cam", "empty", "", r"file is empty"),
    (
        "velo_to_cam",
        "missing key",
        _replace_line(VELO_TO_CAM, "T", None),
        r"\[T\]: missing key; expected 3 numbers",
    ),
    (
        "velo_to_cam",
        "wrong count",
        _replace_line(VELO_TO_CAM, "T", "T: 0 0 0 0"),
        r"\[T, line 3\]: expected 3 numbers, got 4",
    ),
    (
        "velo_to_cam",
        "non-numeric",
        _replace_line(VELO_TO_CAM, "R", "R: 1 0 0 0 1 0 0 0 I"),
        r"\[R, line 2\]: expected 9 numbers, found non-numeric 'I'",
    ),
    (
        "velo_to_cam",
        "non-orthonormal",
        _scaled_first_row(VELO_TO_CAM, "R", 0.9),
        r"\[R, line 2\]: rotation is not orthonormal",
    ),
    ("velo_to_cam", "truncated", VELO_TO_CAM[: VELO_TO_CAM.index("T:")], r"\[T\]: missing key"),
    ("velo_to_cam", "empty", "", r"file is empty"),
]


@pytest.mark.parametrize(
    "which, case, text, message", RAW_CORPUS, ids=[f"{c[0]}-{c[1]}" for c in RAW_CORPUS]
)
def test_raw_malformed_corpus(raw, which, case, text, message):
    cc, vc = raw
    bad = cc if which == "cam_to_cam" else vc
    bad.write_text(text)
    with pytest.raises(CalibrationError, match=message) as info:
        read_kitti_raw_calibration(cc, vc)
    assert str(info.value).startswith(str(bad))


def test_raw_missing_files(raw, tmp_path):
    cc, vc = raw
    with pytest.raises(CalibrationError, match="file not found"):
        read_kitti_raw_calibration(tmp_path / "missing.txt", vc)
    with pytest.raises(CalibrationError, match="file not found"):
        read_kitti_raw_calibration(cc, tmp_path / "missing.txt")
