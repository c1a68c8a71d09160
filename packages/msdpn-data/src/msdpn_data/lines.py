"""N lines of a sequence's multi-line LiDAR as a view's sparse input (``--lines N``).

Instead of the 2D scan, ``proj_d`` (and so the ``proj-d`` input) holds the pixels that N of the
LiDAR's lines keep, by one recipe of :mod:`msdpn_core.lines` (``--line-protocol``). The recipe
is applied to the stored LiDAR image at its native size, before any crop or resize, since the
pitch recipes bin each frame's own pitch range as the peers do on the image they load. The kept
pixels are then back-projected with the native camera (``K^-1 [u, v, 1] z``, each its LiDAR
point) and projected into the sample camera, z-buffered like any ``proj-d``: at the native size
every kept pixel lands on itself, and at any other size, crop or augmentation each point lands
where that camera sees it.

The default recipe is ``rings`` (true ring ids) where the sequence's rings are known (a raw scan
was converted); elsewhere ``--line-protocol`` must name one of the pitch recipes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.lines import LineProtocolError, back_project, check_line_protocol, keep_lines
from msdpn_core.projection import depth_image, project_points
from msdpn_core.transform import RigidTransform

from msdpn_data.augment import SampleGeometry


@dataclass(frozen=True)
class LidarRig:
    """What a sequence says of its multi-line LiDAR (the store's ``lidar`` attribute).

    Attributes:
        lasers: the sensor's lasers (64 for the HDL-64E).
        rings: whether each pixel's true ring is stored.
        lidar_to_camera: LiDAR points to camera points, ``None`` where not known.
    """

    lasers: int
    rings: bool
    lidar_to_camera: RigidTransform | None = None

    @classmethod
    def of(cls, lidar: dict[str, Any] | None, lidar_to_camera: RigidTransform | None) -> LidarRig | None:
        """The rig of a sequence's ``lidar`` attribute (``None``: the sequence has no LiDAR)."""
        if lidar is None:
            return None
        return cls(int(lidar["lasers"]), bool(lidar["rings"]), lidar_to_camera)


class LineInput:
    """N lines of one rig's LiDAR, chosen at the native size and drawn in any sample camera.

    Args:
        lines: N.
        protocol: the recipe (:data:`msdpn_core.lines.LINE_PROTOCOLS`); ``None``: ``rings``.
        lidar: the rig's LiDAR; ``None`` is refused.
        camera: the rig's native camera (the stored images').
        where: the store, named in error messages.
        name: the sequence, named in error messages.

    Raises:
        LineProtocolError: no LiDAR, or a recipe or line count this LiDAR cannot take.
    """

    def __init__(self, lines: int, protocol: str | None, lidar: LidarRig | None, camera: PinholeCamera,
                 where: Path | str = "frame renderer", name: str = "") -> None:
        of = f" {name!r}" if name else ""
        if lidar is None:
            raise LineProtocolError(f"{where}: sequence{of} has no multi-line LiDAR, which --lines {lines} keeps lines of "
                        f"(msdpn-data convert kitti-dc writes one)")
        self.protocol = protocol or "rings"
        try:
            check_line_protocol(lines, self.protocol, rings=lidar.rings, extrinsics=lidar.lidar_to_camera is not None,
                                lasers=lidar.lasers)
        except LineProtocolError as exc:
            default = "" if protocol else " (the default where the rings are known)"
            raise LineProtocolError(f"{where}: sequence{of}: {exc}{default}") from None
        self.lines, self.lidar, self.camera = lines, lidar, camera

    def kept(self, depth: np.ndarray, ring: np.ndarray | None) -> np.ndarray:
        """``(H0, W0)`` bool: the pixels of a stored LiDAR image (metres) the recipe keeps."""
        return keep_lines(depth, self.lines, self.protocol, ring=ring, camera=self.camera,
                          lidar_to_camera=self.lidar.lidar_to_camera, lasers=self.lidar.lasers)

    def depth(self, depth: np.ndarray, ring: np.ndarray | None, geo: SampleGeometry) -> np.ndarray:
        """The kept lines as ``(H, W)`` float32 metres in the sample geometry ``geo`` (0 = none).

        Args:
            depth: ``(H0, W0)`` the stored LiDAR depth image, metres, 0 = no point.
            ring: ``(H0, W0)`` uint8 rings, or ``None`` where they are not stored.
            geo: the sample's camera, and the map from the native camera frame to it.
        """
        _, _, points = back_project(np.where(self.kept(depth, ring), depth, 0), self.camera)
        hits = project_points(points @ np.asarray(geo.camera_map, np.float64).T, geo.camera)
        return depth_image(hits, geo.camera)
