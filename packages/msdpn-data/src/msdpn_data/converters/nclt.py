"""NCLT (University of Michigan North Campus Long-Term) into the store.

Per frame: a Ladybug3 Cam5 image, undistorted with the dataset's ``U2D`` map and rotated upright;
the nearest Hokuyo scan in time (the 2D laser input); the nearest ``velodyne_sync`` scan,
projected into the rotated camera (the ground truth). See docs/datasets/nclt.md.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
from msdpn_core.calibration.nclt import (
    HOKUYO_4M_TO_BODY,
    HOKUYO_30M_TO_BODY,
    LB3_IMAGE_SIZE,
    VELODYNE_TO_BODY,
    NcltCameraCalibration,
    read_nclt_camera_calibration,
)
from msdpn_core.camera import PinholeCamera, size_text
from msdpn_core.errors import CalibrationError, GeometryError
from msdpn_core.projection import depth_image, project_points
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

from msdpn_data.converters.jobs import FrameJob, SequenceJob, SourceFrame
from msdpn_data.converters.matching import match_nearest
from msdpn_data.converters.velodyne import read_nclt_velodyne
from msdpn_data.files import (
    EmptyScanError,
    MissingSourceError,
    SourceFormatError,
    TruncatedFileError,
    read_color_image,
    require_dir,
    require_file,
)

#: The paper's date split (Sec. IV-A).
PAPER_SPLIT = {
    "2012-01-08": "train", "2012-03-25": "train", "2012-05-11": "train",
    "2012-01-15": "test", "2012-03-31": "test", "2012-08-04": "test", "2012-11-04": "test",
}
#: Valid ground truth, metres (the HDL-32E's rated range is 100 m).
DEPTH_RANGE = (0.1, 100.0)
HOKUYO_SCALE, HOKUYO_OFFSET = 0.005, -100.0


@dataclass(frozen=True)
class HokuyoModel:
    """The beam layout of one of NCLT's Hokuyos (see docs/datasets/nclt.md for the derivation).

    Beam ``i`` is at ``angle_min + i * increment``; beams before ``first_valid`` lie outside the
    sensor's measuring area and are stored as no-returns.
    """

    file: str
    beams: int
    angle_min_deg: float
    increment_deg: float
    range_min: float
    range_max: float
    to_body: RigidTransform
    first_valid: int = 0

    @property
    def record(self) -> np.dtype:
        return np.dtype([("utime", "<u8"), ("r", "<u2", (self.beams,))])


HOKUYOS = {
    # UTM-30LX: 1081 steps over 270 deg, 0.25 deg apart, 0.1-30 m.
    "30m": HokuyoModel("hokuyo_30m.bin", 1081, -135.0, 0.25, 0.1, 30.0, HOKUYO_30M_TO_BODY),
    # URG-04LX: an encoder of 1024 steps a turn with step 384 straight ahead; a record holds steps
    # 0..725 (726 = the last measuring step + 1), of which 44..725 measure; 0.02-5.6 m.
    "4m": HokuyoModel(
        "hokuyo_4m.bin", 726, -384 * 360.0 / 1024, 360.0 / 1024, 0.02, 5.6, HOKUYO_4M_TO_BODY, first_valid=44
    ),
}


@dataclass(frozen=True)
class NcltOptions:
    """Options of an NCLT conversion (they become the store's ``options``)."""

    dates: tuple[str, ...] = ()
    split: dict[str, str] | None = None
    camera: int = 5
    laser: str = "30m"
    tolerance: float = 0.0125
    gt_tolerance: float = 0.05
    velodyne_frame: str = "body"
    calib_dir: Path | None = None

    def as_options(self) -> dict[str, object]:
        return {
            "dates": list(self.dates), "split": dict(sorted((self.split or PAPER_SPLIT).items())),
            "camera": self.camera, "laser": self.laser, "tolerance_s": self.tolerance,
            "gt_tolerance_s": self.gt_tolerance, "velodyne_frame": self.velodyne_frame,
        }


def read_hokuyo(path: Path, model: HokuyoModel) -> tuple[np.ndarray, np.ndarray]:
    """Read a Hokuyo log: records of a ``<u8`` utime (microseconds) and ``beams`` ``<u2`` values.

    Returns:
        ``utime`` ``(N,)`` int64 microseconds and ``ranges`` ``(N, beams)`` read-only uint16 raw
        values (memory-mapped; metres = ``v * 0.005 - 100``, see :func:`hokuyo_scan`).
    """
    path = require_file(path, f"Hokuyo log {model.file}")
    size, rec = path.stat().st_size, model.record.itemsize
    if size == 0:
        raise EmptyScanError(path, "Hokuyo log has no records")
    if size % rec:
        raise TruncatedFileError(
            path, f"record {size // rec} is cut short: {size % rec} of {rec} bytes "
            f"(8-byte utime + {model.beams} uint16)",
        )
    data = np.memmap(path, dtype=model.record, mode="r")
    return data["utime"].astype(np.int64), data["r"]


def hokuyo_scan(raw: np.ndarray, model: HokuyoModel) -> LaserScan:
    """One record's ``(beams,)`` raw values -> a LaserScan in metres (REP-103 laser frame)."""
    ranges = raw.astype(np.float64) * HOKUYO_SCALE + HOKUYO_OFFSET
    ranges[: model.first_valid] = np.nan
    return LaserScan(ranges.astype(np.float32), np.radians(model.angle_min_deg),
                     np.radians(model.increment_deg), model.range_min, model.range_max)


@functools.lru_cache(maxsize=2)
def read_u2d_map(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read an NCLT ``U2D_CamN_WxH.txt`` map for :func:`cv2.remap`.

    The first line is a header holding the width and height (the first two integers, as the
    devkit's ``undistort.py`` reads them); each following line is ``row col v u``: the undistorted
    pixel ``(row, col)`` takes the distorted image's value at row ``v``, column ``u``.

    Returns:
        ``map_u`` and ``map_v``, ``(H, W)`` float32 distorted-image coordinates.
    """
    path = require_file(path, "undistortion map")
    with open(path, "rb") as f:
        header = f.readline().decode("ascii", "replace")
        body = f.read()
    sizes = [int(s) for s in re.findall(r"\d+", header)]
    if len(sizes) < 2:
        raise SourceFormatError(path, f"header line {header.strip()!r} has no width and height")
    w, h = sizes[0], sizes[1]
    values = np.fromstring(body.decode("ascii", "replace"), dtype=np.float64, sep=" ")
    if values.size != 4 * w * h:
        raise TruncatedFileError(path, f"expected {w * h} lines 'row col v u' after the header "
                                       f"({size_text((h, w))}, HxW), got {values.size / 4:g}")
    rows = values.reshape(-1, 4)
    r, c = rows[:, 0].astype(np.int64), rows[:, 1].astype(np.int64)
    if r.min() < 0 or r.max() >= h or c.min() < 0 or c.max() >= w:
        raise SourceFormatError(path, f"row/col outside the {size_text((h, w))} (HxW) image of the header")
    map_u = np.full((h, w), -1.0, dtype=np.float32)
    map_v = np.full((h, w), -1.0, dtype=np.float32)
    map_u[r, c] = rows[:, 3]
    map_v[r, c] = rows[:, 2]
    return map_u, map_v


def undistort(image: np.ndarray, maps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Undistort ``(H, W, 3)`` uint8 with a U2D map (bilinear, black outside)."""
    return cv2.remap(image, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


# --- the 90 degree rotation ----------------------------------------------------------------------
#: The stored (raw) image -> rotated image: cv2 code and the camera-frame rotation that goes with it.
#: Clockwise: pixel (u, v) -> (H-1-v, u), camera (x, y, z) -> (-y, x, z).
#: Counter-clockwise: pixel (u, v) -> (v, W-1-u), camera (x, y, z) -> (y, -x, z).
ROTATIONS = {
    "cw": (cv2.ROTATE_90_CLOCKWISE, np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])),
    "ccw": (cv2.ROTATE_90_COUNTERCLOCKWISE, np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])),
}


def upright_rotation(down_in_camera: np.ndarray) -> str:
    """Which rotation puts gravity at the image's bottom: ``"cw"``, ``"ccw"`` or ``"none"``.

    ``down_in_camera``: ``(3,)`` the world's down direction in the camera frame. Down along +x
    (the raw image's right) needs a clockwise turn, along -x a counter-clockwise one.
    """
    x, y = float(down_in_camera[0]), float(down_in_camera[1])
    if abs(x) <= abs(y):
        return "none"
    return "cw" if x > 0 else "ccw"


def rotate_camera(camera: PinholeCamera, direction: str) -> tuple[PinholeCamera, RigidTransform]:
    """Intrinsics of the image rotated by 90 deg, and the camera -> rotated camera transform.

    The rotation of the image is a rotation of the camera frame about its optical axis (the
    returned transform) plus a swap of the intrinsics' axes: ``fx' = fy``, ``fy' = fx`` and the
    principal point moves with the pixels.
    """
    if direction == "none":
        return camera, RigidTransform.identity()
    if abs(camera.skew) > 1e-9:
        raise GeometryError(f"cannot rotate a camera with skew {camera.skew} by 90 degrees")
    w, h = camera.width, camera.height
    if direction == "cw":
        cx, cy = h - 1 - camera.cy, camera.cx
    else:
        cx, cy = camera.cy, w - 1 - camera.cx
    rotated = PinholeCamera(fx=camera.fy, fy=camera.fx, cx=cx, cy=cy, width=h, height=w)
    return rotated, RigidTransform(ROTATIONS[direction][1], np.zeros(3))


def rotate_image(image: np.ndarray, direction: str) -> np.ndarray:
    """Rotate ``(H, W, ...)`` by 90 deg as :func:`rotate_camera` does the intrinsics."""
    return image if direction == "none" else np.ascontiguousarray(cv2.rotate(image, ROTATIONS[direction][0]))


# --- layout --------------------------------------------------------------------------------------
def _first_dir(*candidates: Path) -> Path | None:
    return next((c for c in candidates if c.is_dir()), None)


def _first_file(*candidates: Path) -> Path | None:
    return next((c for c in candidates if c.is_file()), None)


def date_paths(source: Path, date: str, camera: int, laser: HokuyoModel) -> tuple[Path, Path, Path]:
    """``(image_dir, velodyne_sync_dir, hokuyo_file)`` of one date.

    Accepts the archives extracted into one folder (``SOURCE/DATE/{lb3,velodyne_sync,hokuyo_*}``)
    or extracted where the downloader puts them (``SOURCE/{images,velodyne_data,hokuyo_data}/DATE``).
    """
    cam = f"lb3/Cam{camera}"
    image_dir = _first_dir(source / date / cam, source / "images" / date / cam)
    vel_dir = _first_dir(source / date / "velodyne_sync", source / "velodyne_data" / date / "velodyne_sync")
    hokuyo = _first_file(source / date / laser.file, source / "hokuyo_data" / date / laser.file)
    if image_dir is None:
        raise MissingSourceError(source / date / cam, "image folder not found (extract DATE_lb3.tar.gz)")
    if vel_dir is None:
        raise MissingSourceError(source / date / "velodyne_sync", "folder not found (extract DATE_vel.tar.gz)")
    if hokuyo is None:
        raise MissingSourceError(source / date / laser.file, "not found (extract DATE_hokuyo.tar.gz)")
    return image_dir, vel_dir, hokuyo


def calibration_paths(source: Path, calib_dir: Path | None, camera: int) -> tuple[Path, Path, Path]:
    """``(K_camN.csv, x_lb3_cN.csv, U2D_CamN_1616X1232.txt)``: in ``calib_dir`` (default
    ``SOURCE/cam_params``); the U2D map there, in ``SOURCE/U2D`` or in ``SOURCE``."""
    cdir = Path(calib_dir).resolve() if calib_dir is not None else source / "cam_params"
    require_dir(cdir, "camera calibration (cam_params)")
    u2d_name = f"U2D_Cam{camera}_{LB3_IMAGE_SIZE[0]}X{LB3_IMAGE_SIZE[1]}.txt"
    u2d = _first_file(cdir / u2d_name, source / "U2D" / u2d_name, source / u2d_name)
    if u2d is None:
        raise MissingSourceError(cdir / u2d_name, "undistortion map not found (extract U2D_ALL_1616X1232.tar.gz)")
    return (require_file(cdir / f"K_cam{camera}.csv", "intrinsics"),
            require_file(cdir / f"x_lb3_c{camera}.csv", "camera pose"), u2d)


def _utimes(paths: list[Path]) -> np.ndarray:
    try:
        return np.array([int(p.stem) for p in paths], dtype=np.int64)
    except ValueError:
        bad = next(p for p in paths if not p.stem.isdigit())
        raise SourceFormatError(bad, "file name is not a utime (microseconds)") from None


# --- frames --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NcltGeometry:
    """Everything a frame's conversion needs that does not change within a conversion."""

    maps: tuple[np.ndarray, np.ndarray]
    rotation: str
    camera: PinholeCamera
    cloud_to_camera: RigidTransform     # velodyne_sync points -> rotated camera
    laser_to_camera: RigidTransform
    laser: HokuyoModel


def build_geometry(calib: NcltCameraCalibration, u2d: Path, laser: HokuyoModel,
                   velodyne_frame: str) -> NcltGeometry:
    """Undistortion map, rotation and transforms, checked against each other."""
    maps = read_u2d_map(u2d)
    h, w = maps[0].shape
    camera = calib.camera(w, h)
    if not (0 <= camera.cx < w and 0 <= camera.cy < h):
        raise CalibrationError(calib.k_path, f"principal point ({camera.cx:.1f}, {camera.cy:.1f}) lies "
                               f"outside the {size_text((h, w))} (HxW) image of {u2d.name}: calibration and map "
                               "do not match")
    down = calib.body_to_camera.apply_direction(np.array([0.0, 0.0, 1.0]))  # body z is down
    rotation = upright_rotation(down)
    rotated, cam_to_rot = rotate_camera(camera, rotation)
    body_to_cam = cam_to_rot @ calib.body_to_camera
    cloud_to_body = RigidTransform.identity() if velodyne_frame == "body" else VELODYNE_TO_BODY
    return NcltGeometry(maps, rotation, rotated, body_to_cam @ cloud_to_body, body_to_cam @ laser.to_body,
                        laser)


def project_cloud(points: np.ndarray, geo: NcltGeometry) -> np.ndarray:
    """``(N, 3)`` velodyne_sync points -> ``(H, W)`` float32 metres in the rotated image, 0 = none."""
    depth = depth_image(project_points(geo.cloud_to_camera.apply(points), geo.camera), geo.camera)
    depth[(depth < DEPTH_RANGE[0]) | (depth > DEPTH_RANGE[1])] = 0.0
    return depth


def scan_to_cloud_gap(cloud_body: np.ndarray, scan_body: np.ndarray, band: float = 0.2) -> float:
    """How well a 2D scan lies on a 3D cloud: the median horizontal distance (metres) from each
    scan point to the nearest cloud point within ``band`` metres of the scan's mean height.

    Args:
        cloud_body: ``(N, 3)`` cloud points in the body frame.
        scan_body: ``(M, 3)`` valid scan points in the body frame.

    Returns:
        The median gap, metres; ``inf`` when no cloud point lies in the band.
    """
    if scan_body.shape[0] == 0:
        return float("inf")
    near = cloud_body[np.abs(cloud_body[:, 2] - scan_body[:, 2].mean()) < band, :2]
    if near.shape[0] == 0:
        return float("inf")
    near = near[:: max(1, near.shape[0] // 4000)]  # bound the (M, 4000) distance matrix
    s = scan_body[:, :2]
    d2 = (s**2).sum(axis=1)[:, None] + (near**2).sum(axis=1)[None, :] - 2.0 * s @ near.T
    return float(np.median(np.sqrt(np.maximum(d2.min(axis=1), 0.0))))


def velodyne_frame_note(date: str, cloud: Path, raw_scan: np.ndarray, laser: HokuyoModel, chosen: str) -> str:
    """Check which frame the velodyne_sync points are in, against the Hokuyo seen at the same time.

    Both sensors see the same walls, so the scan (in the body frame through its fixed transform)
    must lie on the cloud read in the right frame; the wrong frame is off by the Velodyne's
    0.96 m height and 90 deg yaw.
    """
    points, _ = read_nclt_velodyne(cloud)
    scan = hokuyo_scan(np.asarray(raw_scan), laser)
    scan_body = laser.to_body.apply(scan.points())
    gaps = {"body": scan_to_cloud_gap(points, scan_body),
            "velodyne": scan_to_cloud_gap(VELODYNE_TO_BODY.apply(points), scan_body)}
    best = min(gaps, key=gaps.__getitem__)
    text = (f"velodyne_sync frame check ({date}, {cloud.name}): the {laser.file} returns lie a median "
            f"{gaps['body']:.3f} m from the cloud read in the body frame, {gaps['velodyne']:.3f} m read "
            f"in the Velodyne frame; converted as '{chosen}'")
    if best != chosen:
        text += f" -- the '{best}' frame fits better: consider --velodyne-frame {best}"
    return text


def _loader(image: Path, cloud: Path, raw_scan: np.ndarray, geo: NcltGeometry) -> Callable[[], SourceFrame]:
    def load() -> SourceFrame:
        rgb = read_color_image(image)
        h, w = geo.maps[0].shape
        if rgb.shape[:2] != (h, w):
            raise CalibrationError(image, f"image is {size_text(rgb.shape[:2])}, the undistortion "
                                   f"map and calibration are for {size_text((h, w))} (HxW)")
        rgb = rotate_image(undistort(rgb, geo.maps), geo.rotation)
        points, _ = read_nclt_velodyne(cloud)
        return SourceFrame(rgb, project_cloud(points, geo), hokuyo_scan(np.asarray(raw_scan), geo.laser))

    return load


def nclt_jobs(source: Path, options: NcltOptions) -> tuple[list[SequenceJob], list[str]]:
    """One job per date, and notes for the summary (dates of the split that are absent)."""
    source = require_dir(Path(source).resolve(), "NCLT source")  # provenance must not depend on the cwd
    split = options.split or PAPER_SPLIT
    laser = HOKUYOS[options.laser]
    dates = list(options.dates) or [d for d in PAPER_SPLIT if (source / d).is_dir()
                                    or (source / "images" / d).is_dir()]
    notes = []
    if not options.dates:
        absent = [d for d in PAPER_SPLIT if d not in dates]
        if absent:
            notes.append(f"paper dates not found under {source}: {', '.join(absent)}")
    if not dates:
        raise MissingSourceError(source, f"none of the dates {', '.join(PAPER_SPLIT)} found; give --dates")
    unassigned = [d for d in dates if d not in split]
    if unassigned:
        raise MissingSourceError(unassigned[0], "date has no split; add it to --split")
    k, x, u2d = calibration_paths(source, options.calib_dir, options.camera)
    geo = build_geometry(read_nclt_camera_calibration(k, x), u2d, laser, options.velodyne_frame)
    gravity = tuple(laser.to_body.inverse().apply_direction(np.array([0.0, 0.0, 1.0])).tolist())
    jobs = []
    for date in dates:
        image_dir, vel_dir, hokuyo = date_paths(source, date, options.camera, laser)
        images = sorted(image_dir.glob("*.tiff"))
        if not images:
            raise MissingSourceError(image_dir, "no .tiff images")
        clouds = sorted(vel_dir.glob("*.bin"))
        scan_t, raw = read_hokuyo(hokuyo, laser)
        img_t, cloud_t = _utimes(images), _utimes(clouds)
        scan_i = match_nearest(img_t * 1e-6, scan_t * 1e-6, options.tolerance)
        cloud_i = match_nearest(img_t * 1e-6, cloud_t * 1e-6, options.gt_tolerance)
        both = np.flatnonzero((scan_i >= 0) & (cloud_i >= 0))
        if both.size:
            notes.append(velodyne_frame_note(date, clouds[cloud_i[both[0]]], raw[scan_i[both[0]]], laser,
                                             options.velodyne_frame))
        frames = []
        for img, t, si, ci in zip(images, img_t, scan_i, cloud_i, strict=True):
            if si < 0:
                reason = f"no {laser.file} scan within {options.tolerance * 1e3:g} ms"
                frames.append(FrameJob(img.stem, t * 1e-6, skip_reason=reason))
            elif ci < 0:
                reason = f"no velodyne_sync scan within {options.gt_tolerance * 1e3:g} ms"
                frames.append(FrameJob(img.stem, t * 1e-6, skip_reason=reason))
            else:
                frames.append(FrameJob(img.stem, t * 1e-6, _loader(img, clouds[ci], raw[si], geo)))
        jobs.append(SequenceJob(
            name=date, split=split[date], camera=geo.camera, laser_to_camera=geo.laser_to_camera,
            frames=frames, gravity=gravity,  # type: ignore[arg-type]
            provenance={"dataset": "nclt", "sources": [str(image_dir), str(vel_dir), str(hokuyo)],
                        "calibration": [str(k), str(x), str(u2d)], "image_rotation": geo.rotation,
                        "velodyne_frame": options.velodyne_frame, "laser": laser.file},
            reopen=functools.partial(_reopen, source, options, date),
        ))
    return jobs, notes


def _reopen(source: Path, options: NcltOptions, date: str, _stack: ExitStack) -> SequenceJob:
    """The job of ``date`` alone, built again (in a conversion worker)."""
    return nclt_jobs(source, replace(options, dates=(date,)))[0][0]
