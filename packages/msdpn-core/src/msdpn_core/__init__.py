"""msdpn-core: the geometry of a camera + 2D LiDAR rig.

Where things live: ``camera`` (intrinsics), ``transform`` (SE(3)), ``scan`` (2D laser scans),
``projection`` (points to pixels, ``proj-d``), ``reference`` (``ref-d``), ``dropout`` (scan
dropout), ``calibration`` (file readers and the msdpn rig file).
"""

from msdpn_core.calibration import LaserSpec, Rig, read_rig, write_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.dropout import decimate_scan, random_beam_dropout
from msdpn_core.errors import CalibrationError, GeometryError, MsdpnError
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

__version__ = "0.1.0"

__all__ = [
    "CalibrationError",
    "GeometryError",
    "LaserScan",
    "LaserSpec",
    "MsdpnError",
    "PinholeCamera",
    "ProjectedPoints",
    "RigidTransform",
    "Rig",
    "__version__",
    "decimate_scan",
    "depth_image",
    "project_points",
    "project_scan",
    "projected_depth",
    "projected_depth_batch",
    "random_beam_dropout",
    "read_rig",
    "reference_depth",
    "scan_depth_images",
    "scan_depth_images_batch",
    "write_rig",
]
