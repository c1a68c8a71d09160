"""ROS ``camera_info`` YAML, as written by ``camera_calibration`` (and as a message dump).

Two spellings are accepted:

- the calibration file: ``image_width``, ``image_height``, ``camera_matrix`` and optionally
  ``projection_matrix``, each matrix a mapping ``{rows, cols, data}``;
- a ``sensor_msgs/CameraInfo`` message dump: ``width``, ``height``, ``K`` (9) and ``P`` (12),
  upper case (ROS 1) or lower case (ROS 2).

Distortion coefficients are not applied: msdpn works on undistorted images. With
``rectified=True`` the intrinsics come from ``P``'s left 3x3 block, the camera matrix of the
rectified image, which is the one to use when images were rectified by ``image_proc``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from msdpn_core.calibration._text import geometry, read_yaml_mapping, yaml_numbers
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import CalibrationError


def _size(data: dict, path: Path, key: str) -> int:
    value = data.get(key)
    if value is None:
        raise CalibrationError(path, "missing key; expected the image size in pixels", key=key)
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise CalibrationError(
            path, f"expected a positive whole number of pixels, got {value!r}", key=key
        )
    return value


def _matrix(data: dict, path: Path, key: str, rows: int, cols: int) -> np.ndarray:
    """A ``{rows, cols, data}`` mapping (calibration file) or a flat list (message dump)."""
    value = data[key]
    if isinstance(value, dict):
        for name, want in (("rows", rows), ("cols", cols)):
            if value.get(name) != want:
                raise CalibrationError(
                    path, f"expected {name}: {want}, got {value.get(name)!r}", key=f"{key}.{name}"
                )
        if "data" not in value:
            raise CalibrationError(
                path, f"missing key; expected {rows * cols} numbers", key=f"{key}.data"
            )
        return yaml_numbers(value["data"], rows * cols, path, f"{key}.data").reshape(rows, cols)
    return yaml_numbers(value, rows * cols, path, key).reshape(rows, cols)


def _first_key(data: dict, names: tuple[str, ...]) -> str | None:
    return next((n for n in names if n in data), None)


def read_camera_info_yaml(path: str | Path, *, rectified: bool = False) -> PinholeCamera:
    """Read a ROS camera_info YAML into intrinsics and image size.

    Args:
        path: the YAML file.
        rectified: use the projection matrix ``P`` (rectified image) instead of ``K``.

    Returns:
        The pinhole camera; skew is ``K[0, 1]``.
    """
    p = Path(path)
    data = read_yaml_mapping(p)
    message = "camera_matrix" not in data and _first_key(data, ("K", "k")) is not None
    width = _size(data, p, "width" if message else "image_width")
    height = _size(data, p, "height" if message else "image_height")
    k_key = _first_key(data, ("K", "k")) if message else "camera_matrix"
    p_key = _first_key(data, ("P", "p") if message else ("projection_matrix",))
    if k_key not in data:
        raise CalibrationError(p, "missing key; expected the 3x3 camera matrix", key=k_key)
    k = _matrix(data, p, k_key, 3, 3)
    cam = geometry(p, k_key, lambda: PinholeCamera.from_matrix(k, width, height))
    if p_key is not None:
        proj = _matrix(data, p, p_key, 3, 4)
        rect = geometry(p, p_key, lambda: PinholeCamera.from_matrix(proj, width, height))
        if rectified:
            return rect
    elif rectified:
        raise CalibrationError(
            p,
            "missing key; rectified=True needs the 3x4 projection matrix",
            key="P" if message else "projection_matrix",
        )
    return cam
