"""KITTI calibration files: odometry ``calib.txt`` and raw ``calib_cam_to_cam.txt`` +
``calib_velo_to_cam.txt``.

Frames. KITTI's rectified cameras share one orientation (rectified cam0); camera ``i`` sits at a
baseline offset that its projection matrix ``P_i = K_i [I | b_i]`` encodes in the 4th column,
``b_i = K_i^-1 P_i[:, 3]``. So the transform into rectified camera ``i`` is a pure translation by
``b_i`` after the transform into rectified cam0, and ``K_i @ velo_to_camera(i).apply(p)``
reproduces ``P_i @ [velo -> rect cam0] @ [p; 1]`` exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from msdpn_core.calibration._text import KeyValueFile, geometry
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import CalibrationError
from msdpn_core.transform import RigidTransform


def _check_projection(path: Path, key: str, p: np.ndarray) -> None:
    """A rectified projection: upper-triangular left block, positive focal lengths."""
    geometry(path, key, lambda: PinholeCamera.from_matrix(p, 1, 1))


def _baseline(p: np.ndarray) -> RigidTransform:
    """The translation ``b = K^-1 P[:, 3]`` from rectified cam0 into the camera of ``P``."""
    k = p[:, :3]
    return RigidTransform(np.eye(3), np.linalg.solve(k, p[:, 3]))


def _camera_index(index: int, available: dict[str, np.ndarray], prefix: str) -> str:
    key = f"{prefix}{index}"
    if key not in available:
        raise KeyError(f"no camera {index}: this calibration has {sorted(available)}")
    return key


@dataclass(frozen=True, eq=False)
class KittiOdometryCalibration:
    """An odometry ``calib.txt``.

    Attributes:
        path: the file read.
        projections: ``"P0"`` .. ``"P3"`` -> ``(3, 4)`` float64 rectified projection matrices.
        velo_to_cam0: ``Tr``, mapping Velodyne points into the rectified cam0 frame.
    """

    path: Path
    projections: dict[str, np.ndarray]
    velo_to_cam0: RigidTransform

    def camera(self, index: int, width: int, height: int) -> PinholeCamera:
        """Intrinsics of rectified camera ``index`` (the left 3x3 block of ``P_index``)."""
        p = self.projections[_camera_index(index, self.projections, "P")]
        return PinholeCamera.from_matrix(p, width, height)

    def velo_to_camera(self, index: int) -> RigidTransform:
        """Velodyne -> rectified camera ``index``, including its baseline offset."""
        p = self.projections[_camera_index(index, self.projections, "P")]
        return _baseline(p / p[2, 2]) @ self.velo_to_cam0


def read_kitti_odometry_calibration(path: str | Path) -> KittiOdometryCalibration:
    """Read a KITTI odometry ``calib.txt`` (keys ``P0``..``P3`` and ``Tr``, 12 numbers each).

    Other keys (``Tr_imu_velo`` in some copies) are ignored.
    """
    f = KeyValueFile(path)
    projections = {}
    for i in range(4):
        key = f"P{i}"
        p = f.matrix(key, 3, 4)
        _check_projection(f.path, f"{key}, line {f.entries[key].line}", p)
        projections[key] = p
    tr = f.numbers("Tr", 12)
    velo = geometry(
        f.path, f"Tr, line {f.entries['Tr'].line}", lambda: RigidTransform.from_kitti_row(tr)
    )
    return KittiOdometryCalibration(f.path, projections, velo)


@dataclass(frozen=True, eq=False)
class KittiRawCalibration:
    """KITTI raw ``calib_cam_to_cam.txt`` + ``calib_velo_to_cam.txt``.

    Attributes:
        cam_to_cam_path, velo_to_cam_path: the files read.
        projections: ``"P_rect_00"`` .. ``"P_rect_03"`` -> ``(3, 4)`` float64.
        image_sizes: ``"S_rect_00"`` .. -> ``(width, height)`` of the rectified images, where
            the file gives them.
        rect_00: ``R_rect_00`` as a rotation (unrectified cam0 -> rectified cam0).
        velo_to_cam0_unrect: ``[R | T]`` of ``calib_velo_to_cam.txt`` (Velodyne -> unrectified cam0).
    """

    cam_to_cam_path: Path
    velo_to_cam_path: Path
    projections: dict[str, np.ndarray]
    image_sizes: dict[str, tuple[int, int]]
    rect_00: RigidTransform
    velo_to_cam0_unrect: RigidTransform

    @property
    def velo_to_cam0(self) -> RigidTransform:
        """Velodyne -> rectified cam0: ``R_rect_00 · [R | T]``."""
        return self.rect_00 @ self.velo_to_cam0_unrect

    def camera(
        self, index: int, width: int | None = None, height: int | None = None
    ) -> PinholeCamera:
        """Intrinsics of rectified camera ``index``; the size defaults to ``S_rect_0<index>``."""
        key = _camera_index(index, self.projections, "P_rect_0")
        if width is None or height is None:
            size = self.image_sizes.get(f"S_rect_0{index}")
            if size is None:
                raise CalibrationError(
                    self.cam_to_cam_path,
                    "no image size; pass width and height",
                    key=f"S_rect_0{index}",
                )
            width, height = size
        return PinholeCamera.from_matrix(self.projections[key], width, height)

    def velo_to_camera(self, index: int) -> RigidTransform:
        """Velodyne -> rectified camera ``index``: ``K^-1 P_rect_0i · R_rect_00 · [R | T]``."""
        p = self.projections[_camera_index(index, self.projections, "P_rect_0")]
        return _baseline(p / p[2, 2]) @ self.velo_to_cam0


def read_kitti_raw_calibration(
    cam_to_cam_path: str | Path, velo_to_cam_path: str | Path
) -> KittiRawCalibration:
    """Read KITTI raw calibration; unknown keys (``calib_time``, ``K_xx``, ``D_xx``...) are ignored.

    Needs ``R_rect_00`` and at least ``P_rect_00``; ``P_rect_01..03`` and ``S_rect_0i`` are read
    where present. From ``calib_velo_to_cam.txt`` it needs ``R`` (9 numbers) and ``T`` (3).
    """
    cc = KeyValueFile(cam_to_cam_path)
    projections: dict[str, np.ndarray] = {}
    sizes: dict[str, tuple[int, int]] = {}
    for i in range(4):
        key = f"P_rect_0{i}"
        if i > 0 and key not in cc:
            continue
        p = cc.matrix(key, 3, 4)
        _check_projection(cc.path, f"{key}, line {cc.entries[key].line}", p)
        projections[key] = p
        skey = f"S_rect_0{i}"
        if skey in cc:
            w, h = cc.numbers(skey, 2)
            if w != round(w) or h != round(h) or w <= 0 or h <= 0:
                raise CalibrationError(
                    cc.path,
                    f"expected a positive whole image size, got {w} x {h}",
                    key=f"{skey}, line {cc.entries[skey].line}",
                )
            sizes[skey] = (int(round(w)), int(round(h)))
    r_rect = cc.matrix("R_rect_00", 3, 3)
    rect = geometry(
        cc.path,
        f"R_rect_00, line {cc.entries['R_rect_00'].line}",
        lambda: RigidTransform(r_rect, np.zeros(3)),
    )
    vc = KeyValueFile(velo_to_cam_path)
    r = vc.matrix("R", 3, 3)
    t = vc.numbers("T", 3)
    velo = geometry(vc.path, f"R, line {vc.entries['R'].line}", lambda: RigidTransform(r, t))
    return KittiRawCalibration(cc.path, vc.path, projections, sizes, rect, velo)
