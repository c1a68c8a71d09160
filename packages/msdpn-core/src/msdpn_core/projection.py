"""Projection of 3D points and laser scans onto the image plane, and the ``proj-d`` image.

Eq. 1-2 of the paper: ``p_c = R p_l + t``, then ``s [u v 1]^T = K p_c``. A point lands on the
pixel whose centre is nearest (``round(u), round(v)``); points behind the camera or outside the
image are dropped, and where several land on one pixel the nearest is kept (a z-buffer).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan, beam_directions, valid_ranges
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
    idx, u, v = _pixels(p[:, 0], p[:, 1], p[:, 2], camera, min_depth)
    zf = p[idx, 2]
    keep = _nearest_per_pixel(v * camera.width + u, zf)
    return ProjectedPoints(u[keep], v[keep], zf[keep].astype(np.float32), idx[keep])


def _pixels(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, camera: PinholeCamera, min_depth: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The points ``(M,)`` float64 ``x, y, z`` (camera frame) that land in the image: their
    positions ``idx`` and int64 pixel columns ``u`` and rows ``v``."""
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
    return idx, u[idx].astype(np.int64), v[idx].astype(np.int64)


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


@dataclass(frozen=True, eq=False)
class ScanStack:
    """Scans with one beam layout as ``(B, N)`` arrays, their beams mapped into a camera frame.

    Attributes:
        members: ``(B,)`` int64 positions of these scans in the sequence they came from.
        ranges: ``(B, N)`` float32 metres.
        valid: ``(B, N)`` bool, each scan's :attr:`LaserScan.valid`.
        x, y, z: ``(B, N)`` float64 camera-frame coordinates of each beam's point, metres; nan
            where the beam is invalid.
    """

    members: np.ndarray
    ranges: np.ndarray
    valid: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray


def stack_scans(scans: Sequence[LaserScan], laser_to_camera: RigidTransform) -> list[ScanStack]:
    """Group ``scans`` by beam layout (count, angles, range limits) and map each group's beams
    into the camera frame with whole-stack arithmetic: the batch functions' common first step.

    The map is written out per coordinate (``x_c = R00 x + R01 y + t0``, the laser's z being 0),
    not as a matrix product, so that a scan's points are bit-for-bit the same whether it is
    mapped alone or in a stack of any size.
    """
    groups: dict[tuple[int, float, float, float, float], list[int]] = {}
    for k, s in enumerate(scans):
        layout = (s.ranges.size, s.angle_min, s.angle_increment, s.range_min, s.range_max)
        groups.setdefault(layout, []).append(k)
    rot, t = laser_to_camera.rotation, laser_to_camera.translation
    stacks = []
    for (n, angle_min, increment, range_min, range_max), members in groups.items():
        ranges = np.stack([scans[k].ranges for k in members])
        valid = valid_ranges(ranges, range_min, range_max)
        cos, sin = beam_directions(angle_min, increment, n)
        r = np.where(valid, ranges, np.nan).astype(np.float64)
        xl, yl = r * cos, r * sin
        x, y, z = (xl * rot[j, 0] + yl * rot[j, 1] + t[j] for j in range(3))
        stacks.append(ScanStack(np.array(members, dtype=np.int64), ranges, valid, x, y, z))
    return stacks


def stack_hits(
    stack: ScanStack, camera: PinholeCamera
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The beams of a stack that hit the image, z-buffered per scan.

    Returns:
        ``(b, beam, u, v, depth)``, ``(M,)`` each: the scan's position in the stack, the beam
        number, the pixel column and row (int64), and the depth (float64 metres); one hit per
        pixel of each scan (the nearest; among equals the lowest beam), ordered by scan, then
        pixel.
    """
    # Flat (scan, beam) positions: 2-D np.nonzero costs ten times flatnonzero here.
    flat = np.flatnonzero(stack.valid)
    z = stack.z.ravel()[flat]
    idx, u, v = _pixels(stack.x.ravel()[flat], stack.y.ravel()[flat], z, camera, 1e-6)
    b, beam = np.divmod(flat[idx], stack.valid.shape[1])
    z = z[idx]
    keep = _nearest_per_pixel((b * camera.height + v) * camera.width + u, z)
    return b[keep], beam[keep], u[keep], v[keep], z[keep]


def rasterise_stack(stack: ScanStack, camera: PinholeCamera, out: np.ndarray) -> None:
    """Write the ``proj-d`` of each scan of ``stack`` into ``out[stack.members]``; ``out`` is
    ``(B, H, W)`` float32 and must be 0 where nothing lands."""
    b, _, u, v, z = stack_hits(stack, camera)
    out[stack.members[b], v, u] = z


def project_scan(
    scan: LaserScan, camera: PinholeCamera, laser_to_camera: RigidTransform
) -> ProjectedPoints:
    """Project a scan's valid beams into the image; ``index`` refers to beam numbers."""
    (stack,) = stack_scans([scan], laser_to_camera)
    _, beam, u, v, z = stack_hits(stack, camera)
    return ProjectedPoints(u, v, z.astype(np.float32), beam)


def projected_depth(
    scan: LaserScan, camera: PinholeCamera, laser_to_camera: RigidTransform
) -> np.ndarray:
    """The ``proj-d`` input: the scan's sparse depth image, ``(H, W)`` float32 metres, 0 = none."""
    return projected_depth_batch([scan], camera, laser_to_camera)[0]


def projected_depth_batch(
    scans: Sequence[LaserScan], camera: PinholeCamera, laser_to_camera: RigidTransform
) -> np.ndarray:
    """``proj-d`` of several scans seen through one camera: ``(B, H, W)`` float32 metres, equal
    to stacking :func:`projected_depth` of each, computed in whole-batch numpy calls (a loader's
    per-call overhead, not the arithmetic, dominates a single 2D scan)."""
    out = np.zeros((len(scans), *camera.size), dtype=np.float32)
    for stack in stack_scans(scans, laser_to_camera):
        rasterise_stack(stack, camera, out)
    return out
