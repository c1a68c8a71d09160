"""msdpn-core: the geometry of a camera + 2D LiDAR rig.

Where things live: ``camera`` (intrinsics), ``transform`` (SE(3)), ``scan`` (2D laser scans),
``projection`` (points to pixels, ``proj-d``), ``reference`` (``ref-d``), ``dropout`` (scan
dropout), ``lines`` (N lines of a multi-line LiDAR, each peer's recipe), ``calibration`` (file readers and the msdpn rig file), ``inputs`` (the input-method
names), ``errors`` (the user-facing error types, a full disk among them) and ``atomic``
(replacing a file in one step).

The names below are imported on first use, so that a package needing only ``inputs`` or
``errors`` (msdpn-models) does not load NumPy through this one.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Public name -> the submodule that defines it.
_EXPORTS: dict[str, str] = {
    "LaserSpec": "calibration", "Rig": "calibration", "read_rig": "calibration", "write_rig": "calibration",
    "PinholeCamera": "camera",
    "decimate_scan": "dropout", "random_beam_dropout": "dropout",
    "atomic_write": "atomic",
    "CalibrationError": "errors", "DiskFullError": "errors", "GeometryError": "errors", "MsdpnError": "errors",
    "one_line": "errors", "writing": "errors",
    "INPUT_METHODS": "inputs", "InputMethod": "inputs",
    "ProjectedPoints": "projection", "depth_image": "projection", "project_points": "projection",
    "project_scan": "projection", "projected_depth": "projection", "projected_depth_batch": "projection",
    "reference_depth": "reference", "scan_depth_images": "reference", "scan_depth_images_batch": "reference",
    "LaserScan": "scan",
    "RigidTransform": "transform",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'msdpn_core' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"msdpn_core.{_EXPORTS[name]}"), name)
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def __dir__() -> list[str]:
    return __all__


if TYPE_CHECKING:
    from msdpn_core.atomic import atomic_write
    from msdpn_core.calibration import LaserSpec, Rig, read_rig, write_rig
    from msdpn_core.camera import PinholeCamera
    from msdpn_core.dropout import decimate_scan, random_beam_dropout
    from msdpn_core.errors import (
        CalibrationError,
        DiskFullError,
        GeometryError,
        MsdpnError,
        one_line,
        writing,
    )
    from msdpn_core.inputs import INPUT_METHODS, InputMethod
    from msdpn_core.projection import (
        ProjectedPoints,
        depth_image,
        project_points,
        project_scan,
        projected_depth,
        projected_depth_batch,
    )
    from msdpn_core.reference import reference_depth, scan_depth_images, scan_depth_images_batch
    from msdpn_core.scan import LaserScan
    from msdpn_core.transform import RigidTransform
