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
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    # Whole-array arithmetic in place, then one compaction: fresh large temporaries (page
    # faults) and compacting the front points first both cost more than the arithmetic.
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.divide(x, z)
        v = np.divide(y, z)
        u *= camera.fx  # u = fx * x/z + skew * y/z + cx, in that order of operations
        if camera.skew != 0:  # without skew the term adds exactly 0: skipping it changes nothing
            u += camera.skew * v
        u += camera.cx
        np.rint(u, out=u)
        v *= camera.fy
        v += camera.cy
        np.rint(v, out=v)
        keep = (z > min_depth) & (z < np.inf) & (u >= 0) & (u < camera.width)
        keep &= (v >= 0) & (v < camera.height)
    idx = np.flatnonzero(keep)  # comparisons with nan are False: non-finite points drop out
    u, v, zf = u[idx].astype(np.int64), v[idx].astype(np.int64), z[idx]
    flat = v * camera.width + u
    keep = _nearest_per_pixel(flat, zf)
    return ProjectedPoints(u[keep], v[keep], zf[keep].astype(np.float32), idx[keep])


def _nearest_per_pixel(flat: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Positions of the z-buffer winners, ordered by pixel.

    The winner of a pixel is its smallest ``z``; among equal ``z``, the earliest point (what a
    stable ``np.lexsort((z, flat))`` picks). One unstable integer sort by pixel (numpy's SIMD
    sort, several times faster than lexsort), a per-run minimum of ``z``, then the smallest
    position among the points that attain it.
    """
    if flat.size == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.argsort(flat)
    fs, zs = flat[order], z[order]
    starts = np.ones(fs.size, dtype=bool)
    starts[1:] = fs[1:] != fs[:-1]
    run = np.cumsum(starts) - 1
    run_min = np.minimum.reduceat(zs, np.flatnonzero(starts))
    cand = np.flatnonzero(zs == run_min[run])
    cand_run = run[cand]
    first = np.ones(cand.size, dtype=bool)
    first[1:] = cand_run[1:] != cand_run[:-1]
    return np.minimum.reduceat(order[cand], np.flatnonzero(first))


def depth_image(hits: ProjectedPoints, camera: PinholeCamera) -> np.ndarray:
    """Rasterise hits into an ``(H, W)`` float32 depth image in metres, 0 = no observation."""
    img = np.zeros(camera.size, dtype=np.float32)
    img[hits.v, hits.u] = hits.depth
    return img


def project_scan(
    scan: LaserScan, camera: PinholeCamera, laser_to_camera: RigidTransform
) -> ProjectedPoints:
    """Project a scan's valid beams into the image; ``index`` refers to beam numbers."""
    return project_beams(laser_to_camera.apply(scan.points(keep_invalid=True)), scan.valid, camera)


def project_beams(
    points_camera: np.ndarray, valid: np.ndarray, camera: PinholeCamera
) -> ProjectedPoints:
    """Project the ``valid`` rows of a scan's camera-frame points; ``index`` refers to rows.

    Args:
        points_camera: ``(N, 3)`` one point per beam in the camera frame, metres.
        valid: ``(N,)`` bool, the beams with a return (``LaserScan.valid``).
        camera: intrinsics and image size.
    """
    beams = np.flatnonzero(valid)
    hits = project_points(points_camera[beams], camera)
    return ProjectedPoints(hits.u, hits.v, hits.depth, beams[hits.index])


def projected_depth(
    scan: LaserScan, camera: PinholeCamera, laser_to_camera: RigidTransform
) -> np.ndarray:
    """The ``proj-d`` input: the scan's sparse depth image, ``(H, W)`` float32 metres, 0 = none."""
    return depth_image(project_scan(scan, camera, laser_to_camera), camera)
