"""Projection of 3D points and laser scans onto the image plane, and the ``proj-d`` image.

Eq. 1-2 of the paper: ``p_c = R p_l + t``, then ``s [u v 1]^T = K p_c``. A point lands on the
pixel whose centre is nearest (``round(u), round(v)``); points behind the camera or outside the
image are dropped, and where several land on one pixel the nearest is kept (a z-buffer).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform


@dataclass(frozen=True)
class ProjectedPoints:
    """The points that hit the image, after the z-buffer.

    Attributes:
        u: ``(M,)`` int64 pixel columns.
        v: ``(M,)`` int64 pixel rows.
        depth: ``(M,)`` float32 depth (camera z), metres.
        index: ``(M,)`` int64 index of each hit in the input points.
    """

    u: np.ndarray
    v: np.ndarray
    depth: np.ndarray
    index: np.ndarray

    def __len__(self) -> int:
        return int(self.u.size)


def project_points(
    points_camera: np.ndarray, camera: PinholeCamera, *, min_depth: float = 1e-6
) -> ProjectedPoints:
    """Project camera-frame points, z-buffered to one point per pixel.

    Args:
        points_camera: ``(N, 3)`` points in the camera frame, metres.
        camera: intrinsics and image size.
        min_depth: points with ``z <= min_depth`` (behind or at the camera) are dropped.

    Returns:
        The surviving hits, one per pixel (the nearest), ordered by flat pixel index.
    """
    p = np.asarray(points_camera, dtype=np.float64).reshape(-1, 3)
    z = p[:, 2]
    front = np.flatnonzero(np.isfinite(z) & (z > min_depth))
    pf, zf = p[front], z[front]
    xn, yn = pf[:, 0] / zf, pf[:, 1] / zf
    u = np.rint(camera.fx * xn + camera.skew * yn + camera.cx)
    v = np.rint(camera.fy * yn + camera.cy)
    inside = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    u, v, zf, idx = u[inside].astype(np.int64), v[inside].astype(np.int64), zf[inside], front[inside]
    flat = v * camera.width + u
    # z-buffer: sort by pixel, then depth; the first of each pixel run is the nearest.
    order = np.lexsort((zf, flat))
    flat_sorted = flat[order]
    first = np.ones(order.size, dtype=bool)
    first[1:] = flat_sorted[1:] != flat_sorted[:-1]
    keep = order[first]
    return ProjectedPoints(u[keep], v[keep], zf[keep].astype(np.float32), idx[keep])


def depth_image(hits: ProjectedPoints, camera: PinholeCamera) -> np.ndarray:
    """Rasterise hits into an ``(H, W)`` float32 depth image in metres, 0 = no observation."""
    img = np.zeros(camera.size, dtype=np.float32)
    img[hits.v, hits.u] = hits.depth
    return img


def project_scan(
    scan: LaserScan, camera: PinholeCamera, laser_to_camera: RigidTransform
) -> ProjectedPoints:
    """Project a scan's valid beams into the image; ``index`` refers to beam numbers."""
    pts = scan.points(keep_invalid=True)
    beams = np.flatnonzero(scan.valid)
    hits = project_points(laser_to_camera.apply(pts[beams]), camera)
    return ProjectedPoints(hits.u, hits.v, hits.depth, beams[hits.index])


def projected_depth(
    scan: LaserScan, camera: PinholeCamera, laser_to_camera: RigidTransform
) -> np.ndarray:
    """The ``proj-d`` input: the scan's sparse depth image, ``(H, W)`` float32 metres, 0 = none."""
    return depth_image(project_scan(scan, camera, laser_to_camera), camera)
