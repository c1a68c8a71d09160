import re
from pathlib import Path

import numpy as np
import pytest
from msdpn_core.calibration import LaserSpec, Rig, read_rig, write_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import CalibrationError, GeometryError
from msdpn_core.transform import RigidTransform, rotation_from_rpy

DOC = Path(__file__).resolve().parents[3] / "docs" / "rig-file.md"
LEVEL = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])

RIG = """\
msdpn_rig: 1
camera:
  width: 640
  height: 480
  fx: 615.3
  fy: 615.7
  cx: 320.1
  cy: 241.2
laser_to_camera:
  translation: [0.0, 0.12, -0.03]
  rpy_deg: [-90.0, 0.0, -90.0]
laser:
  model: Hokuyo UST-20LX
  angle_min_deg: -135.0
  angle_increment_deg: 0.25
  beams: 1081
  range_min: 0.02
  range_max: 20.0
gravity: [0.0, 0.0, -1.0]
"""


def _write(tmp_path, text, name="rig.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _doc_block(start: str) -> str:
    blocks = re.findall(r"```yaml\n(.*?)```", DOC.read_text(), flags=re.S)
    return next(b for b in blocks if b.startswith(start))


def test_the_documented_examples_read(tmp_path):
    example = _doc_block("msdpn_rig:")
    rig = read_rig(_write(tmp_path, example))
    assert isinstance(rig, Rig)
    assert rig.laser.beams == 1081 and rig.laser.model == "Hokuyo UST-20LX"
    # the example mounts the camera level above the laser, looking along the laser's x axis
    np.testing.assert_allclose(rig.laser_to_camera.rotation, LEVEL, atol=1e-12)
    np.testing.assert_allclose(rig.laser_to_camera.translation, [0.0, 0.12, 0.03])
    # the same mount written as camera_to_laser with a quaternion
    start, end = example.index("laser_to_camera:"), example.index("laser:\n")
    inverse = example[:start] + _doc_block("camera_to_laser:") + example[end:]
    other = read_rig(_write(tmp_path, inverse, "inverse.yaml"))
    assert other.laser_to_camera.allclose(rig.laser_to_camera, atol=1e-12)


def test_reads_every_field(tmp_path):
    rig = read_rig(_write(tmp_path, RIG))
    assert rig.camera == PinholeCamera(
        fx=615.3, fy=615.7, cx=320.1, cy=241.2, width=640, height=480
    )
    assert rig.laser.angle_min == pytest.approx(np.deg2rad(-135.0))
    assert rig.laser.angle_increment == pytest.approx(np.deg2rad(0.25))
    assert rig.laser.angle_max == pytest.approx(np.deg2rad(135.0))
    assert (rig.laser.range_min, rig.laser.range_max) == (0.02, 20.0)
    np.testing.assert_allclose(
        rig.laser_to_camera.rotation, rotation_from_rpy(*np.deg2rad([-90, 0, -90]))
    )
    np.testing.assert_array_equal(rig.laser_to_camera.translation, [0.0, 0.12, -0.03])
    np.testing.assert_array_equal(rig.gravity, [0.0, 0.0, -1.0])


def test_the_extrinsic_forms_agree(tmp_path):
    t = [0.05, 0.1, -0.02]
    forms = {
        "matrix": f"laser_to_camera:\n  matrix: {np.vstack([np.c_[LEVEL, t], [0, 0, 0, 1]]).tolist()}\n",
        "rpy": f"laser_to_camera:\n  translation: {t}\n  rpy_deg: [90.0, -90.0, 0.0]\n",
        # LEVEL as a quaternion [x, y, z, w]: 120 degrees about (1, -1, 1) / sqrt(3)
        "quaternion": f"laser_to_camera:\n  translation: {t}\n  quaternion: [0.5, -0.5, 0.5, 0.5]\n",
        "inverse": "camera_to_laser:\n  matrix: "
        f"{RigidTransform(LEVEL, t).inverse().matrix.tolist()}\n",
    }
    base = RIG[: RIG.index("laser_to_camera:")] + RIG[RIG.index("laser:") :]
    for name, block in forms.items():
        rig = read_rig(_write(tmp_path, base + block, f"{name}.yaml"))
        assert rig.laser_to_camera.allclose(RigidTransform(LEVEL, t), atol=1e-12), name


def test_k_matrix_and_radians_are_accepted(tmp_path):
    text = (
        RIG.replace(
            "  fx: 615.3\n  fy: 615.7\n  cx: 320.1\n  cy: 241.2\n",
            "  K: [[615.3, 0.2, 320.1], [0, 615.7, 241.2], [0, 0, 1]]\n",
        )
        .replace("angle_min_deg: -135.0", "angle_min: -2.356194490192345")
        .replace("angle_increment_deg: 0.25", "angle_increment: 0.004363323129985824")
    )
    rig = read_rig(_write(tmp_path, text))
    assert rig.camera.skew == 0.2
    assert rig.laser.angle_min == -2.356194490192345


def test_gravity_defaults_and_is_normalised(tmp_path):
    no_gravity = RIG.replace("gravity: [0.0, 0.0, -1.0]\n", "")
    np.testing.assert_array_equal(read_rig(_write(tmp_path, no_gravity)).gravity, [0.0, 0.0, -1.0])
    tilted = RIG.replace("gravity: [0.0, 0.0, -1.0]", "gravity: [0.0, 0.1, -2.0]")
    g = read_rig(_write(tmp_path, tilted)).gravity
    np.testing.assert_allclose(g, np.array([0.0, 0.1, -2.0]) / np.linalg.norm([0.0, 0.1, -2.0]))


@pytest.mark.parametrize("model", ["LDS-01", None])
def test_write_read_round_trip_is_exact(tmp_path, model):
    rng = np.random.default_rng(0)
    rig = Rig(
        camera=PinholeCamera(
            fx=512.123456789, fy=511.9, cx=303.7, cy=227.1, width=608, height=456, skew=0.01
        ),
        laser_to_camera=RigidTransform(
            rotation_from_rpy(*rng.uniform(-3, 3, 3)), rng.normal(size=3)
        ),
        laser=LaserSpec(
            -np.pi, np.deg2rad(1.0), 360, 0.12, np.inf if model is None else 3.5, model
        ),
        gravity=np.array([0.01, -0.02, -0.9997]),
    )
    path = tmp_path / "out.yaml"
    write_rig(path, rig)
    back = read_rig(path)
    assert back.camera == rig.camera and back.laser == rig.laser
    np.testing.assert_array_equal(back.laser_to_camera.matrix, rig.laser_to_camera.matrix)
    np.testing.assert_allclose(back.gravity, rig.gravity, rtol=1e-15)
    assert path.read_text().startswith("# msdpn rig file")


def test_laser_spec_makes_scans():
    spec = LaserSpec(-1.0, 0.5, 5, 0.1, 10.0, "toy")
    scan = spec.scan(np.array([1.0, 2.0, 0.0, 4.0, 50.0]))
    assert scan.valid.tolist() == [True, True, False, True, False]
    assert LaserSpec.from_scan(scan, "toy") == spec
    with pytest.raises(GeometryError, match="expected 5 ranges"):
        spec.scan(np.ones(4))


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(beams=0),
        dict(beams=2.5),
        dict(angle_increment=0.0),
        dict(range_min=5.0, range_max=1.0),
        dict(angle_min=np.nan),
        dict(model=3),
    ],
)
def test_laser_spec_validation(kwargs):
    base = dict(angle_min=-1.0, angle_increment=0.5, beams=5, range_min=0.1, range_max=10.0)
    with pytest.raises(GeometryError):
        LaserSpec(**{**base, **kwargs})


def test_rig_rejects_zero_gravity():
    with pytest.raises(GeometryError):
        Rig(
            PinholeCamera(1.0, 1.0, 0.0, 0.0, 2, 2),
            RigidTransform.identity(),
            LaserSpec(0.0, 0.1, 3, 0.0, 1.0),
            gravity=np.zeros(3),
        )


def _sub(old: str, new: str) -> str:
    assert old in RIG
    return RIG.replace(old, new)


CORPUS = [
    ("missing section", _sub("laser:\n  model", "lazer:\n  model"), r"\[lazer\]: unknown key"),
    ("missing laser", RIG[: RIG.index("laser:")], r"\[laser\]: missing section"),
    ("missing key", _sub("  fx: 615.3\n", ""), r"\[camera.fx\]: missing key; expected a number"),
    (
        "wrong count",
        _sub("[0.0, 0.12, -0.03]", "[0.0, 0.12]"),
        r"\[laser_to_camera.translation\]: expected 3 numbers, got 2",
    ),
    (
        "non-numeric",
        _sub("fy: 615.7", "fy: six hundred"),
        r"\[camera.fy\]: expected a number, got 'six hundred'",
    ),
    (
        "non-numeric list",
        _sub("[0.0, 0.12, -0.03]", "[0.0, x, -0.03]"),
        r"\[laser_to_camera.translation\]: expected 3 numbers, found non-numeric 'x'",
    ),
    (
        "non-orthonormal",
        _sub(
            "  translation: [0.0, 0.12, -0.03]\n  rpy_deg: [-90.0, 0.0, -90.0]\n",
            "  matrix: [[1, 0, 0, 0], [0, 1, 0.1, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n",
        ),
        r"\[laser_to_camera.matrix\]: rotation is not orthonormal",
    ),
    (
        "reflection",
        _sub(
            "  translation: [0.0, 0.12, -0.03]\n  rpy_deg: [-90.0, 0.0, -90.0]\n",
            "  matrix: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]\n",
        ),
        r"\[laser_to_camera.matrix\]: rotation has det",
    ),
    (
        "non-unit quaternion",
        _sub("rpy_deg: [-90.0, 0.0, -90.0]", "quaternion: [0, 0, 0, 2]"),
        r"\[laser_to_camera.quaternion\]: quaternion .* must have unit norm",
    ),
    (
        "two rotations",
        _sub("rpy_deg: [-90.0, 0.0, -90.0]", "rpy_deg: [0, 0, 0]\n  quaternion: [0, 0, 0, 1]"),
        r"\[laser_to_camera.rpy_deg\]: expected exactly one of rpy_deg or quaternion",
    ),
    (
        "both extrinsics",
        RIG + "camera_to_laser:\n  matrix: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n",
        r"\[laser_to_camera\]: expected exactly one of laser_to_camera or camera_to_laser",
    ),
    ("typo", _sub("range_max: 20.0", "range_maxx: 20.0"), r"\[laser.range_maxx\]: unknown key"),
    (
        "both angle forms",
        _sub("angle_min_deg: -135.0", "angle_min_deg: -135.0\n  angle_min: -2.35"),
        r"\[laser.angle_min\]: expected exactly one of angle_min or angle_min_deg",
    ),
    (
        "whole beams",
        _sub("beams: 1081", "beams: 1081.0"),
        r"\[laser.beams\]: expected a whole number",
    ),
    (
        "inconsistent ranges",
        _sub("range_min: 0.02", "range_min: 30.0"),
        r"\[laser\]: scan range limits must satisfy",
    ),
    ("camera size", _sub("width: 640", "width: -640"), r"\[camera\]: image size must be positive"),
    (
        "zero gravity",
        _sub("gravity: [0.0, 0.0, -1.0]", "gravity: [0, 0, 0]"),
        r"\[gravity\]: gravity must be a non-zero vector",
    ),
    (
        "version",
        _sub("msdpn_rig: 1", "msdpn_rig: 2"),
        r"\[msdpn_rig\]: unsupported rig format version 2",
    ),
    ("no version", _sub("msdpn_rig: 1\n", ""), r"\[msdpn_rig\]: missing key"),
    (
        "section not a mapping",
        RIG[: RIG.index("camera:")] + "camera: [640, 480]\n" + RIG[RIG.index("laser_to_camera:") :],
        r"\[camera\]: expected a mapping, got list",
    ),
    (
        "truncated",
        RIG[: RIG.index("  beams:") + 9],
        r"\[laser.beams\]: expected a whole number, got None",
    ),
    ("empty", "", r": file is empty"),
]


@pytest.mark.parametrize("case, text, message", CORPUS, ids=[c[0] for c in CORPUS])
def test_malformed_corpus(tmp_path, case, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(CalibrationError, match=message) as info:
        read_rig(path)
    assert str(info.value).startswith(str(path))


def test_missing_file(tmp_path):
    with pytest.raises(CalibrationError, match=r"rig.yaml: file not found"):
        read_rig(tmp_path / "rig.yaml")


HOSTILE = {
    # a list that holds itself: flattening it never ended
    "recursive": ("laser_to_camera:\n  matrix: &m [[1, 0, 0, 0], *m]\n",
                  r"\[laser_to_camera.matrix\]: a recursive YAML alias: the value holds itself"),
    "recursive mapping": ("laser_to_camera: &l\n  translation: [0, 0, 0]\n  rpy_deg: *l\n",
                          r"\[laser_to_camera.rpy_deg\]: a recursive YAML alias"),
    # nine lines, a billion numbers once the aliases are followed
    "expanding": ("laser_to_camera:\n  translation: [0, 0, 0]\n  rpy_deg: [0, 0, 0]\n"
                  "x1: &x1 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n"
                  + "".join(f"x{k + 1}: &x{k + 1} [{', '.join([f'*x{k}'] * 10)}]\n" for k in range(1, 9)),
                  r"expands to more than 10000 values \(an alias used over and over\)"),
    # flattening stops at the count the field needs
    "long": ("laser_to_camera:\n  translation: &t [0, 0, 0, 1]\n  rpy_deg: [0, 0, 0]\n",
             r"\[laser_to_camera.translation\]: expected 3 numbers, got more"),
}


@pytest.mark.parametrize("case", HOSTILE, ids=list(HOSTILE))
def test_hostile_aliases_are_refused_naming_the_key(tmp_path, case):
    extrinsics, error = HOSTILE[case]
    start, end = RIG.index("laser_to_camera:"), RIG.index("laser:\n")
    path = _write(tmp_path, RIG[:start] + extrinsics + RIG[end:])
    with pytest.raises(CalibrationError, match=rf"rig\.yaml.*{error}"):
        read_rig(path)
