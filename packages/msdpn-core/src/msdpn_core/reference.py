"""``ref-d``: Liao et al.'s reference depth map, the scan polyline extruded along gravity.

Definition (docs/concepts/reference-depth.md):

1. Consecutive beams ``i, i+1`` are joined by a straight segment when both are valid and
   ``|r_i - r_{i+1}| < max_gap``.
2. Each segment is extruded along the gravity direction ``g`` (both ways, without limit) into a
   planar strip ``{a + s (b - a) + lambda g : s in [0, 1], lambda real}``.
3. ``ref-d`` at a pixel is the camera z of the point where the pixel-centre ray meets a strip,
   the nearest if it meets several, and 0 where it meets none.

Method. Project everything along ``g`` onto the plane through the camera centre perpendicular
to ``g``. A strip becomes a 2D segment and a pixel ray becomes a 2D direction; the ray meets the
strip exactly when its direction lies in the segment's angular interval, at the ray parameter
``mu = cross(a, e) / cross(d, e)`` (``e = b - a``, all 2D), and because the ray is scaled to
unit camera z, ``mu`` is the depth. So each pixel needs only its angle ``theta`` about the
gravity axis: sort pixels by ``theta``, find each segment's pixel range by binary search, and
take the minimum depth per pixel with one scatter-min over all (segment, pixel) pairs.

When gravity is the camera's +-y axis and K has no skew (a level, upright rig), all pixels of a
column share ``theta`` and depth, so the work is per column and the result is broadcast down the
columns; the general path handles any gravity and skew, and the tests check both agree.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import GeometryError
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

_DEFAULT_GRAVITY = (0.0, 0.0, -1.0)
_LEVEL_TOL = 1e-9  # |g_cam - (0, +-1, 0)| below this takes the per-column path
_OUTSIDE = 10.0  # an angle outside [-pi, pi]: never inside a segment's interval


def reference_depth(
    scan: LaserScan,
    camera: PinholeCamera,
    laser_to_camera: RigidTransform,
    *,
    gravity: np.ndarray | None = None,
    max_gap: float = 0.3,
) -> np.ndarray:
    """The ``ref-d`` image of one scan.

    Args:
        scan: the 2D scan (laser frame).
        camera: intrinsics and image size of the target image.
        laser_to_camera: maps laser-frame points into the camera frame.
        gravity: ``(3,)`` direction of gravity in the laser frame (any non-zero length; default
            ``(0, 0, -1)``, a level laser).
        max_gap: neighbouring beams are joined only if their ranges differ by less than this,
            metres.

    Returns:
        ``(H, W)`` float32 depth (camera z) in metres, 0 where no strip is hit.
    """
    if not (max_gap > 0):
        raise GeometryError(f"max_gap must be positive, got {max_gap}")
    g_cam = laser_to_camera.apply_direction(_unit(gravity))
    segments = _segments(scan, laser_to_camera, max_gap)
    level = (
        camera.skew == 0
        and min(np.abs(g_cam - (0.0, 1.0, 0.0)).max(), np.abs(g_cam - (0.0, -1.0, 0.0)).max())
        < _LEVEL_TOL
    )
    if level:
        # e_a = camera x, e_b = camera z: a column's ray is (x_n, 0, 1) in the plane.
        xn = (np.arange(camera.width, dtype=np.float64) - camera.cx) / camera.fx
        a, b = segments[0][:, [0, 2]], segments[1][:, [0, 2]]
        cols = _min_depth(np.arctan2(xn, 1.0), xn, np.ones_like(xn), a, b)
        return np.ascontiguousarray(np.broadcast_to(cols, camera.size))
    return _reference_depth_general(camera, g_cam, segments)


def _reference_depth_general(
    camera: PinholeCamera, g_cam: np.ndarray, segments: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """Per-pixel path for any gravity direction and skew; ``g_cam`` is unit, camera frame."""
    order, theta, da, db, e_a, e_b = _pixel_pencil(camera, *map(float, g_cam))
    basis = np.stack([e_a, e_b], axis=1)
    depth = _min_depth(theta, da, db, segments[0] @ basis, segments[1] @ basis)
    out = np.empty(camera.width * camera.height, dtype=np.float32)
    out[order] = depth
    return out.reshape(camera.size)


def _unit(gravity: np.ndarray | None) -> np.ndarray:
    g = np.asarray(_DEFAULT_GRAVITY if gravity is None else gravity, dtype=np.float64).reshape(-1)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or np.linalg.norm(g) < 1e-12:
        raise GeometryError(f"gravity must be a finite non-zero 3-vector, got {g.tolist()}")
    return g / np.linalg.norm(g)


def _segments(
    scan: LaserScan, laser_to_camera: RigidTransform, max_gap: float
) -> tuple[np.ndarray, np.ndarray]:
    """Segment end points ``(S, 3)``, ``(S, 3)`` in the camera frame, metres."""
    r = scan.ranges
    valid = scan.valid
    join = valid[:-1] & valid[1:]
    with np.errstate(invalid="ignore"):
        join &= np.abs(r[1:] - r[:-1]) < max_gap
    i = np.flatnonzero(join)
    pts = laser_to_camera.apply(scan.points(keep_invalid=True))
    return pts[i], pts[i + 1]


@lru_cache(maxsize=4)  # ~32 bytes per pixel each
def _pixel_pencil(camera: PinholeCamera, gx: float, gy: float, gz: float) -> tuple[np.ndarray, ...]:
    """Pixels sorted by their angle about the gravity axis through the camera centre.

    Returns ``order`` (flat pixel indices, ``(H*W,)``), the sorted ``theta`` and the 2D ray
    components ``da, db`` in the basis ``e_a, e_b`` of the plane perpendicular to gravity.
    Cached: a sequence reuses one camera and one gravity for every frame.
    """
    g = np.array([gx, gy, gz])
    fwd = np.array([0.0, 0.0, 1.0])
    e_b = fwd - (fwd @ g) * g
    if np.linalg.norm(e_b) < 1e-6:  # looking along gravity: any perpendicular will do
        e_b = np.array([0.0, 1.0, 0.0]) - g[1] * g
    e_b /= np.linalg.norm(e_b)
    e_a = np.cross(g, e_b)
    rays = camera.pixel_rays().reshape(-1, 3)
    da, db = rays @ e_a, rays @ e_b
    theta = np.arctan2(da, db)
    theta[np.hypot(da, db) < 1e-12] = _OUTSIDE  # a ray along gravity meets no strip
    order = np.argsort(theta, kind="stable")
    result = (order, theta[order], da[order], db[order], e_a, e_b)
    for a in result:
        a.setflags(write=False)
    return result


def _min_depth(
    theta: np.ndarray,
    da: np.ndarray,
    db: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
) -> np.ndarray:
    """Nearest strip depth for rays sorted by ``theta``; float32, 0 = no hit.

    Args:
        theta: ``(M,)`` increasing ray angles about the gravity axis.
        da, db: ``(M,)`` ray components in the plane basis (ray scaled to unit camera z).
        a, b: ``(S, 2)`` segment ends in the same plane basis, metres.
    """
    e = b - a
    num = a[:, 0] * e[:, 1] - a[:, 1] * e[:, 0]
    # A segment whose line passes through the axis is seen edge-on; one parallel to gravity
    # collapses to a point. Neither covers any area of the image.
    ok = (np.abs(num) > 1e-12) & (np.hypot(e[:, 0], e[:, 1]) > 1e-12)
    a, e, num = a[ok], e[ok], num[ok]
    th_a = np.arctan2(a[:, 0], a[:, 1])
    end = a + e
    span = np.remainder(np.arctan2(end[:, 0], end[:, 1]) - th_a + np.pi, 2 * np.pi) - np.pi
    lo = th_a + np.minimum(span, 0.0)
    hi = th_a + np.maximum(span, 0.0)
    # Intervals that cross the +-pi cut are split in two.
    wrap_hi, wrap_lo = hi > np.pi, lo < -np.pi
    seg = np.arange(lo.size)
    seg = np.concatenate([seg, seg[wrap_hi], seg[wrap_lo]])
    lo = np.concatenate(
        [np.maximum(lo, -np.pi), np.full(wrap_hi.sum(), -np.pi), lo[wrap_lo] + 2 * np.pi]
    )
    hi = np.concatenate(
        [np.minimum(hi, np.pi), hi[wrap_hi] - 2 * np.pi, np.full(wrap_lo.sum(), np.pi)]
    )
    k0 = np.searchsorted(theta, lo, side="left")
    k1 = np.searchsorted(theta, hi, side="right")
    counts = np.maximum(k1 - k0, 0)
    total = int(counts.sum())
    best = np.full(theta.size, np.inf)
    if total:
        start = np.cumsum(counts) - counts
        which = np.repeat(np.arange(counts.size), counts)
        k = np.arange(total) - start[which] + k0[which]
        s = seg[which]
        depth = num[s] / (da[k] * e[s, 1] - db[k] * e[s, 0])
        hit = depth > 0
        np.minimum.at(best, k[hit], depth[hit])
    best[~np.isfinite(best)] = 0.0
    return best.astype(np.float32)
