"""The msdpn rig file: one YAML file describing a user's camera + 2D LiDAR robot.

The format is documented, with a full example, in ``docs/rig-file.md``. Unknown keys are errors
(a misspelt optional key would otherwise be silently ignored).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from msdpn_core.calibration._text import geometry, read_yaml_mapping, yaml_numbers
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import CalibrationError, GeometryError
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform, rotation_from_quaternion, rotation_from_rpy

RIG_FORMAT_VERSION = 1


@dataclass(frozen=True)
class LaserSpec:
    """The fixed geometry of a 2D laser (ROS LaserScan fields that do not change per scan).

    Attributes:
        angle_min: angle of beam 0, radians (counter-clockwise about the laser's +z).
        angle_increment: angle between beams, radians (non-zero).
        beams: number of beams per scan.
        range_min, range_max: valid range interval ``[range_min, range_max)``, metres.
        model: optional sensor name, e.g. ``"Hokuyo UST-20LX"``.
    """

    angle_min: float
    angle_increment: float
    beams: int
    range_min: float
    range_max: float
    model: str | None = None

    def __post_init__(self) -> None:
        if isinstance(self.beams, bool) or int(self.beams) != self.beams or self.beams <= 0:
            raise GeometryError(f"laser beams must be a positive whole number, got {self.beams!r}")
        object.__setattr__(self, "beams", int(self.beams))
        for name in ("angle_min", "angle_increment", "range_min", "range_max"):
            object.__setattr__(self, name, float(getattr(self, name)))
        # LaserScan performs the remaining checks (finite angles, increment, range limits).
        self.scan(np.zeros(self.beams, dtype=np.float32))
        if self.model is not None and not isinstance(self.model, str):
            raise GeometryError(f"laser model must be a string, got {self.model!r}")

    @property
    def angle_max(self) -> float:
        """Angle of the last beam, radians."""
        return self.angle_min + (self.beams - 1) * self.angle_increment

    def scan(self, ranges: np.ndarray) -> LaserScan:
        """A scan with this geometry; ``ranges`` is ``(beams,)`` metres."""
        r = np.asarray(ranges)
        if r.shape != (self.beams,):
            raise GeometryError(f"expected {self.beams} ranges for this laser, got shape {r.shape}")
        return LaserScan(r, self.angle_min, self.angle_increment, self.range_min, self.range_max)

    @classmethod
    def from_scan(cls, scan: LaserScan, model: str | None = None) -> LaserSpec:
        return cls(
            scan.angle_min, scan.angle_increment, len(scan), scan.range_min, scan.range_max, model
        )


def _unit_gravity(g: object) -> np.ndarray:
    v = np.array(g, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise GeometryError(f"gravity must be 3 finite numbers, got {v.tolist()}")
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        raise GeometryError("gravity must be a non-zero vector")
    return v / n


@dataclass(frozen=True, eq=False)
class Rig:
    """A camera + 2D laser rig.

    Attributes:
        camera: intrinsics and image size.
        laser_to_camera: maps laser-frame points into the camera frame.
        laser: the laser's fixed scan geometry.
        gravity: ``(3,)`` unit vector in the laser frame pointing down (normalised on creation).
    """

    camera: PinholeCamera
    laser_to_camera: RigidTransform
    laser: LaserSpec
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))

    def __post_init__(self) -> None:
        g = _unit_gravity(self.gravity)
        g.setflags(write=False)
        object.__setattr__(self, "gravity", g)


# ---- reading -------------------------------------------------------------------------------

_CAMERA_KEYS = {"width", "height", "fx", "fy", "cx", "cy", "skew", "K"}
_EXTRINSIC_KEYS = {"matrix", "translation", "rpy_deg", "quaternion"}
_LASER_KEYS = {
    "model",
    "angle_min",
    "angle_min_deg",
    "angle_increment",
    "angle_increment_deg",
    "beams",
    "range_min",
    "range_max",
}
_TOP_KEYS = {"msdpn_rig", "camera", "laser_to_camera", "camera_to_laser", "laser", "gravity"}


class _Section:
    """Typed access to one mapping of the rig file, with errors that name ``section.key``."""

    def __init__(self, path: Path, data: object, name: str, allowed: set[str]) -> None:
        if not isinstance(data, dict):
            raise CalibrationError(path, f"expected a mapping, got {type(data).__name__}", key=name)
        unknown = sorted(set(map(str, data)) - allowed)
        if unknown:
            raise CalibrationError(
                path,
                f"unknown key; expected one of {sorted(allowed)}",
                key=f"{name}.{unknown[0]}" if name else unknown[0],
            )
        self.path, self.data, self.name = path, data, name

    def key(self, k: str) -> str:
        return f"{self.name}.{k}" if self.name else k

    def number(self, k: str, *, default: float | None = None, whole: bool = False) -> float:
        if k not in self.data:
            if default is not None:
                return default
            raise CalibrationError(self.path, "missing key; expected a number", key=self.key(k))
        v = self.data[k]
        if (
            isinstance(v, bool)
            or not isinstance(v, (int, float))
            or (whole and not isinstance(v, int))
        ):
            want = "a whole number" if whole else "a number"
            raise CalibrationError(self.path, f"expected {want}, got {v!r}", key=self.key(k))
        return v

    def one_of(self, *names: str) -> str:
        present = [n for n in names if n in self.data]
        if len(present) != 1:
            got = ", ".join(present) if present else "neither"
            raise CalibrationError(
                self.path,
                f"expected exactly one of {' or '.join(names)}, got {got}",
                key=self.key(names[0]),
            )
        return present[0]


def _read_camera(path: Path, data: object) -> PinholeCamera:
    s = _Section(path, data, "camera", _CAMERA_KEYS)
    width, height = int(s.number("width", whole=True)), int(s.number("height", whole=True))
    if "K" in s.data:
        clash = sorted({"fx", "fy", "cx", "cy", "skew"} & set(s.data))
        if clash:
            raise CalibrationError(
                path, "give either K or fx/fy/cx/cy/skew, not both", key=s.key(clash[0])
            )
        k = yaml_numbers(s.data["K"], 9, path, s.key("K")).reshape(3, 3)
        return geometry(path, s.key("K"), lambda: PinholeCamera.from_matrix(k, width, height))
    vals = {n: s.number(n) for n in ("fx", "fy", "cx", "cy")}
    skew = s.number("skew", default=0.0)
    return geometry(
        path, "camera", lambda: PinholeCamera(width=width, height=height, skew=skew, **vals)
    )


def _read_extrinsics(path: Path, data: object, name: str) -> RigidTransform:
    s = _Section(path, data, name, _EXTRINSIC_KEYS)
    if "matrix" in s.data:
        extra = sorted(set(s.data) - {"matrix"})
        if extra:
            raise CalibrationError(
                path, "give either matrix or translation + rotation, not both", key=s.key(extra[0])
            )
        m = yaml_numbers(s.data["matrix"], 16, path, s.key("matrix")).reshape(4, 4)
        return geometry(path, s.key("matrix"), lambda: RigidTransform.from_matrix(m))
    if "translation" not in s.data:
        raise CalibrationError(
            path,
            "missing key; expected matrix, or translation with rpy_deg or quaternion",
            key=s.key("translation"),
        )
    t = yaml_numbers(s.data["translation"], 3, path, s.key("translation"))
    rot = s.one_of("rpy_deg", "quaternion")
    if rot == "rpy_deg":
        rpy = np.deg2rad(yaml_numbers(s.data[rot], 3, path, s.key(rot)))
        return RigidTransform(rotation_from_rpy(*rpy), t)
    q = yaml_numbers(s.data[rot], 4, path, s.key(rot))
    return geometry(path, s.key(rot), lambda: RigidTransform(rotation_from_quaternion(q), t))


def _read_laser(path: Path, data: object) -> LaserSpec:
    s = _Section(path, data, "laser", _LASER_KEYS)
    angles = {}
    for name in ("angle_min", "angle_increment"):
        which = s.one_of(name, f"{name}_deg")
        v = s.number(which)
        angles[name] = float(np.deg2rad(v)) if which.endswith("_deg") else float(v)
    model = s.data.get("model")
    if model is not None and not isinstance(model, str):
        raise CalibrationError(path, f"expected a string, got {model!r}", key=s.key("model"))
    beams = int(s.number("beams", whole=True))
    rmin, rmax = s.number("range_min"), s.number("range_max")
    return geometry(
        path,
        "laser",
        lambda: LaserSpec(beams=beams, range_min=rmin, range_max=rmax, model=model, **angles),
    )


def read_rig(path: str | Path) -> Rig:
    """Read and validate an msdpn rig file (YAML, see ``docs/rig-file.md``)."""
    p = Path(path)
    top = _Section(p, read_yaml_mapping(p), "", _TOP_KEYS)
    version = top.number("msdpn_rig", whole=True)
    if version != RIG_FORMAT_VERSION:
        raise CalibrationError(
            p,
            f"unsupported rig format version {version}; expected {RIG_FORMAT_VERSION}",
            key="msdpn_rig",
        )
    for k in ("camera", "laser"):
        if k not in top.data:
            raise CalibrationError(p, "missing section", key=k)
    camera = _read_camera(p, top.data["camera"])
    # camera_to_laser is what a ROS tf from the laser to the optical frame gives.
    name = top.one_of("laser_to_camera", "camera_to_laser")
    extrinsics = _read_extrinsics(p, top.data[name], name)
    if name == "camera_to_laser":
        extrinsics = extrinsics.inverse()
    laser = _read_laser(p, top.data["laser"])
    gravity = yaml_numbers(top.data.get("gravity", [0.0, 0.0, -1.0]), 3, p, "gravity")
    return geometry(p, "gravity", lambda: Rig(camera, extrinsics, laser, gravity))


# ---- writing -------------------------------------------------------------------------------


def rig_to_dict(rig: Rig) -> dict:
    """The rig as the plain mapping ``write_rig`` stores (radians, a 4x4 matrix)."""
    c, las = rig.camera, rig.laser
    laser = {
        "angle_min": las.angle_min,
        "angle_increment": las.angle_increment,
        "beams": las.beams,
        "range_min": las.range_min,
        "range_max": las.range_max,
    }
    if las.model is not None:
        laser = {"model": las.model, **laser}
    return {
        "msdpn_rig": RIG_FORMAT_VERSION,
        "camera": {
            "width": c.width,
            "height": c.height,
            "fx": c.fx,
            "fy": c.fy,
            "cx": c.cx,
            "cy": c.cy,
            "skew": c.skew,
        },
        "laser_to_camera": {"matrix": rig.laser_to_camera.matrix.tolist()},
        "laser": laser,
        "gravity": [float(x) for x in rig.gravity],
    }


def write_rig(path: str | Path, rig: Rig) -> None:
    """Write ``rig`` as an msdpn rig file; ``read_rig`` gives back the same values exactly."""
    text = yaml.safe_dump(rig_to_dict(rig), sort_keys=False, default_flow_style=None)
    Path(path).write_text("# msdpn rig file (docs/rig-file.md)\n" + text, encoding="utf-8")
