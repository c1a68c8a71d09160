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
columns. When gravity is parallel to the image plane but turned (what rotation and flip
augmentation make of a level rig) or K has skew, ``theta`` is monotone along each row, and a
per-row count replaces the sort (:func:`_reference_depth_strips`). The general path handles any
gravity and skew and caches its pixel order per camera; the tests check all paths agree.

Batches (:func:`scan_depth_images_batch`): the scans of one camera are stacked
(:func:`msdpn_core.projection.stack_scans`); on the per-column path every scan's segments meet
the same column rays, so one binary search and one scatter-min serve the whole batch, each scan
writing to its own block of columns.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import GeometryError
from msdpn_core.projection import ScanStack, rasterise_stack, stack_scans
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

_DEFAULT_GRAVITY = (0.0, 0.0, -1.0)
_LEVEL_TOL = 1e-9  # |g_cam - (0, +-1, 0)| below this takes the per-column path
_OUTSIDE = 10.0  # an angle outside [-pi, pi]: never inside a segment's interval
_STRIP_MIN_GY = 0.5  # gravity within 60 degrees of the image's v axis takes the per-row path


def reference_depth(
    scan: LaserScan,
    camera: PinholeCamera,
    laser_to_camera: RigidTransform,
    *,
    gravity: np.ndarray | None = None,
    max_gap: float = 0.3,
    bridge: np.ndarray | None = None,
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
        bridge: ``(N,)`` bool, invalid beams that do not break the polyline: the valid beams on
            either side of a run of them are joined (beams removed by scan dropout, which a
            sparser sensor would not have had). ``None``: every invalid beam breaks it.

    Returns:
        ``(H, W)`` float32 depth (camera z) in metres, 0 where no strip is hit.
    """
    return _depth_images(
        [scan], camera, laser_to_camera, gravity, max_gap, None if bridge is None else [bridge], with_proj=False
    )[1][0]


def scan_depth_images(
    scan: LaserScan,
    camera: PinholeCamera,
    laser_to_camera: RigidTransform,
    *,
    gravity: np.ndarray | None = None,
    max_gap: float = 0.3,
    bridge: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``proj-d`` and ``ref-d`` of one scan, mapping its beams into the camera once for both.

    The same as ``(projected_depth(scan, camera, laser_to_camera), reference_depth(scan,
    camera, laser_to_camera, gravity=gravity, max_gap=max_gap, bridge=bridge))``, which is what
    a loader needs.

    Returns:
        ``(proj_d, ref_d)``: two ``(H, W)`` float32 images, metres, 0 = no value.
    """
    proj, ref = scan_depth_images_batch(
        [scan], camera, laser_to_camera, gravity=gravity, max_gap=max_gap,
        bridges=None if bridge is None else [bridge],
    )
    return proj[0], ref[0]


def scan_depth_images_batch(
    scans: Sequence[LaserScan],
    camera: PinholeCamera,
    laser_to_camera: RigidTransform,
    *,
    gravity: np.ndarray | None = None,
    max_gap: float = 0.3,
    bridges: Sequence[np.ndarray | None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`scan_depth_images` of several scans seen through one camera, at once.

    Equal to stacking the single-scan results; the work is done in whole-batch numpy calls,
    because for a 2D scan the per-call overhead, not the arithmetic, dominates (a batch of 16
    costs about half of 16 single calls).

    Args:
        bridges: one ``bridge`` (see :func:`reference_depth`) or ``None`` per scan, or ``None``.

    Returns:
        ``(proj_d, ref_d)``: two ``(B, H, W)`` float32 arrays, metres, 0 = no value.
    """
    proj, ref = _depth_images(scans, camera, laser_to_camera, gravity, max_gap, bridges, with_proj=True)
    assert proj is not None
    return proj, ref


def _depth_images(
    scans: Sequence[LaserScan],
    camera: PinholeCamera,
    laser_to_camera: RigidTransform,
    gravity: np.ndarray | None,
    max_gap: float,
    bridges: Sequence[np.ndarray | None] | None,
    *,
    with_proj: bool,
) -> tuple[np.ndarray | None, np.ndarray]:
    g_cam = _gravity_in_camera(gravity, laser_to_camera, max_gap)
    if bridges is not None and len(bridges) != len(scans):
        raise GeometryError(f"{len(bridges)} bridge masks for {len(scans)} scans")
    shape = (len(scans), *camera.size)
    proj = np.zeros(shape, dtype=np.float32) if with_proj else None
    ref = np.empty(shape, dtype=np.float32)
    for stack in stack_scans(scans, laser_to_camera):
        if proj is not None:
            rasterise_stack(stack, camera, proj)
        bridge = None if bridges is None else _stack_bridges(stack, [bridges[k] for k in stack.members])
        _reference_depths(stack, camera, g_cam, max_gap, bridge, ref)
    return proj, ref


def _stack_bridges(stack: ScanStack, bridges: list[np.ndarray | None]) -> np.ndarray | None:
    """The stack's ``(B, N)`` bridge mask (``None`` if no scan has one), checked."""
    if all(b is None for b in bridges):
        return None
    out = np.zeros(stack.valid.shape, dtype=bool)
    for row, b in zip(out, bridges, strict=True):
        if b is not None:
            b = np.asarray(b)
            if b.dtype != bool or b.shape != row.shape:
                raise GeometryError(f"a bridge mask must be ({row.size},) bool, got {b.dtype} {b.shape}")
            row[:] = b
    return out


def _gravity_in_camera(
    gravity: np.ndarray | None, laser_to_camera: RigidTransform, max_gap: float
) -> np.ndarray:
    """The unit gravity direction in the camera frame, after checking the parameters."""
    if not (max_gap > 0):
        raise GeometryError(f"max_gap must be positive, got {max_gap}")
    return laser_to_camera.apply_direction(_unit(gravity))


def _reference_depths(
    stack: ScanStack,
    camera: PinholeCamera,
    g_cam: np.ndarray,
    max_gap: float,
    bridge: np.ndarray | None,
    out: np.ndarray,
) -> None:
    """Write ``ref-d`` of each scan of ``stack`` into ``out[stack.members]``: per column (all
    scans in one pass), per row or per pixel (module docstring)."""
    b, a, e = _stack_segments(stack, max_gap, bridge)
    gx, gy, gz = (float(x) for x in g_cam)  # Python floats: numpy costs more on 3-vectors
    level = camera.skew == 0 and max(abs(gx), abs(abs(gy) - 1.0), abs(gz)) < _LEVEL_TOL
    if level:
        # e_a = camera x, e_b = camera z: a column's ray is (x_n, 0, 1) in the plane.
        n = stack.members.size
        cols = _min_depth(*_column_rays(camera), a[:, ::2], e[:, ::2], group=b, groups=n)
        out[stack.members] = cols.reshape(n, 1, camera.width)
        return
    strips = abs(gz) < _LEVEL_TOL and abs(gy) >= _STRIP_MIN_GY
    for k, member in enumerate(stack.members):
        seg = (a[b == k], e[b == k])
        if strips:
            out[member] = _reference_depth_strips(camera, g_cam, seg)
        else:
            out[member] = _reference_depth_general(camera, g_cam, seg)


@lru_cache(maxsize=8)
def _column_rays(camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``theta``, ``da``, ``db`` ``(W,)`` of a level camera's columns (rays ``(x_n, 0, 1)``),
    read-only. Cached: a sequence renders every frame with one camera."""
    xn = (np.arange(camera.width, dtype=np.float64) - camera.cx) / camera.fx
    out = (np.arctan2(xn, 1.0), xn, np.ones_like(xn))
    for x in out:
        x.setflags(write=False)
    return out


def _reference_depth_strips(
    camera: PinholeCamera, g_cam: np.ndarray, segments: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """Gravity parallel to the image plane (a level rig turned about the optical axis, zoomed,
    mirrored, or with skew): no pixel sort.

    With ``e_b`` the optical axis every ray has ``db = 1`` and angle ``atan(da)``, and
    ``da = A u + c_v`` is affine along each row. So the interval ends, taken as ``da`` values,
    cut the rays into cells whose column bounds in each row are closed-form; every ray of a cell
    meets the same strips in the same depth order (the polyline does not cross itself), so the
    nearest strip is chosen once per cell, at its middle, and each pixel evaluates its cell's.
    """
    gx, gy = float(g_cam[0]), float(g_cam[1])
    e_a = np.array([gy, -gx, 0.0])  # g x e_b with e_b = (0, 0, 1)
    a = np.stack([segments[0] @ e_a, segments[0][:, 2]], axis=1)
    b = np.stack([segments[1] @ e_a, segments[1][:, 2]], axis=1)
    seg, lo, hi, num, e, _ = _intervals(a, b)
    height, width = camera.size
    y = (np.arange(height, dtype=np.float64) - camera.cy) / camera.fy
    slope = gy / camera.fx  # A, bounded away from 0: every row crosses the cells
    offset = -slope * (camera.cx + camera.skew * y) - gx * y  # c_v, (H,)
    # Only the part of an interval inside the image's angles (all within (-pi/2, pi/2)) counts;
    # the margin keeps the corner pixels, whose angles bound that range, inside it.
    corners = slope * np.array([0.0, width - 1.0]) + offset[[0, -1], None]
    lo = np.maximum(lo, np.arctan(corners.min()) - 1e-6)
    hi = np.minimum(hi, np.arctan(corners.max()) + 1e-6)
    seen = lo <= hi
    if not seen.any():
        return np.zeros(camera.size, np.float32)
    seg, t_lo, t_hi = seg[seen], np.tan(lo[seen]), np.tan(hi[seen])
    # Cell k is the open interval (ends[k], ends[k + 1]) of da; the nearest strip of each.
    ends = np.unique(np.concatenate([t_lo, t_hi]))
    k0 = np.searchsorted(ends, t_lo)
    cell, piece = _expand(k0, np.searchsorted(ends, t_hi) - k0)
    s = seg[piece]
    middle = 0.5 * (ends[cell] + ends[cell + 1])
    depth = num[s] / (middle * e[s, 1] - e[s, 0])
    nearest = np.full(ends.size - 1, np.inf)
    _scatter_nearest(nearest, cell, depth)
    # winner[j]: the strip of the rays with j ends at or below their da (-1: none, below the
    # first end, or at or above the last).
    winner = np.full(ends.size + 1, -1, dtype=np.int32)
    won = (depth == nearest[cell]) & (depth > 0)
    winner[cell[won] + 1] = s[won]
    # Per row, the column from which each end lies at or below da, counted by a cumulative sum.
    # In place where it is easy: fresh (H, W) temporaries cost page faults, not arithmetic.
    at = np.subtract.outer(-offset / slope, -ends / slope)  # (H, n): da = ends[k] at column `at`
    if slope > 0:  # ends[k] <= da from column ceil(at) on
        start = np.ceil(at, out=at)
    else:  # ends[k] <= da up to column floor(at): count those below instead
        start = np.floor(at, out=at)
        start += 1
    np.clip(start, 0, width, out=start)
    flat = start.astype(np.int64)
    flat += np.arange(height)[:, None] * (width + 1)
    marks = np.bincount(flat.ravel(), minlength=height * (width + 1)).reshape(height, width + 1)
    count = np.cumsum(marks, axis=1, out=marks)[:, :width]
    if slope < 0:
        np.subtract(ends.size, count, out=count)
    s = winner[count]
    # depth = num / (da e_1 - e_0) = 1 / (da p - q); index -1 picks an appended dummy strip
    # (p = q = 0) whose depth 1 / 0 is not a hit.
    p, q = (np.append(x / num, 0.0) for x in (e[:, 1], e[:, 0]))
    out = p[s]
    out *= slope * np.arange(width, dtype=np.float64) + offset[:, None]  # da
    out -= q[s]
    with np.errstate(divide="ignore"):
        np.divide(1.0, out, out=out)
    out[~((out > 0) & (out < np.inf))] = 0.0
    return out.astype(np.float32)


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
    # Checked with Python floats: on a 3-vector numpy's per-call cost is most of the work.
    finite = g.shape == (3,) and all(map(math.isfinite, g.tolist()))
    norm = float(np.linalg.norm(g)) if finite else 0.0
    if norm < 1e-12:
        raise GeometryError(f"gravity must be a finite non-zero 3-vector, got {g.tolist()}")
    return g / norm


def _segments(
    scan: LaserScan, laser_to_camera: RigidTransform, max_gap: float
) -> tuple[np.ndarray, np.ndarray]:
    """Segment end points ``(S, 3)``, ``(S, 3)`` of one scan in the camera frame, metres."""
    (stack,) = stack_scans([scan], laser_to_camera)
    return _stack_segments(stack, max_gap)[1:]


def _stack_segments(
    stack: ScanStack, max_gap: float, bridge: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The segments of each scan of ``stack``: consecutive valid beams whose ranges differ by
    less than ``max_gap``, with only ``bridge`` beams (``(B, N)`` bool or ``None``) between them.

    Returns:
        The scan of each segment ``(S,)`` (position in the stack) and its end points ``(S, 3)``,
        ``(S, 3)`` in the camera frame, metres.
    """
    valid, n = stack.valid, stack.valid.shape[1]
    if bridge is None:
        join = valid[:, :-1] & valid[:, 1:]
        with np.errstate(invalid="ignore"):
            join &= np.abs(np.diff(stack.ranges, axis=1)) < max_gap
        b, i = np.divmod(np.flatnonzero(join), n - 1)
        start = b * n + i  # flat positions of each segment's ends
        end = start + 1
    else:
        # Each valid beam and the next valid one (flat positions), joined when they are in the
        # same scan and no beam between them breaks the polyline (count of breakers unchanged).
        flat = np.flatnonzero(valid)
        start, end = flat[:-1], flat[1:]
        breakers = np.cumsum(~valid & ~bridge, axis=1).ravel()
        r = stack.ranges.ravel()
        with np.errstate(invalid="ignore"):
            ok = (start // n == end // n) & (breakers[start] == breakers[end]) & (np.abs(r[end] - r[start]) < max_gap)
        start, end = start[ok], end[ok]
        b = start // n
    xyz = [c.ravel() for c in (stack.x, stack.y, stack.z)]
    return b, np.stack([c[start] for c in xyz], 1), np.stack([c[end] for c in xyz], 1)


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
    # The rays (x_n, y_n, 1) in that basis are affine in (u, v): built by broadcasting, without
    # an (H, W, 3) ray array.
    y = ((np.arange(camera.height, dtype=np.float64) - camera.cy) / camera.fy)[:, None]
    x = (np.arange(camera.width, dtype=np.float64) - camera.cx - camera.skew * y) / camera.fx
    da = (x * e_a[0] + y * e_a[1] + e_a[2]).reshape(-1)
    db = (x * e_b[0] + y * e_b[1] + e_b[2]).reshape(-1)
    theta = np.arctan2(da, db)
    theta[da * da + db * db < 1e-24] = _OUTSIDE  # a ray along gravity meets no strip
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
    group: np.ndarray | None = None,
    groups: int = 1,
) -> np.ndarray:
    """Nearest strip depth for rays sorted by ``theta``; float32, 0 = no hit.

    Args:
        theta: ``(M,)`` increasing ray angles about the gravity axis.
        da, db: ``(M,)`` ray components in the plane basis (ray scaled to unit camera z).
        a, b: ``(S, 2)`` segment ends in the same plane basis, metres.
        group, groups: several scans seen by the same rays at once: ``group`` ``(S,)`` is the
            scan of each segment, in ``range(groups)``; the result is ``(groups * M,)``, scan
            ``g``'s rays at ``g * M`` on.
    """
    seg, lo, hi, num, e, kept = _intervals(a, b)
    k0 = np.searchsorted(theta, lo, side="left")
    k1 = np.searchsorted(theta, hi, side="right")
    k, s = _expand(k0, np.maximum(k1 - k0, 0))
    s = seg[s]
    depth = num[s] / (da[k] * e[s, 1] - db[k] * e[s, 0])
    if group is not None:
        k = k + theta.size * group[kept][s]
    best = np.full(groups * theta.size, np.inf)
    _scatter_nearest(best, k, depth)
    return best.astype(np.float32)


def _intervals(
    a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The angular interval each segment covers about the gravity axis.

    Args:
        a, b: ``(S, 2)`` segment ends in the plane basis, metres.

    Returns:
        ``seg`` ``(P,)`` (the segment of each interval), ``lo``, ``hi`` ``(P,)`` radians within
        ``[-pi, pi]``, and for the kept segments ``num`` ``(S',)`` (``cross(a, e)``), their
        directions ``e`` ``(S', 2)`` and their positions ``kept`` ``(S',)`` among the inputs;
        ``seg`` indexes the latter three.
    """
    e = b - a
    num = a[:, 0] * e[:, 1] - a[:, 1] * e[:, 0]
    # A segment whose line passes through the axis is seen edge-on; one parallel to gravity
    # collapses to a point. Neither covers any area of the image.
    kept = np.flatnonzero((np.abs(num) > 1e-12) & (np.hypot(e[:, 0], e[:, 1]) > 1e-12))
    a, e, num = a[kept], e[kept], num[kept]
    th_a = np.arctan2(a[:, 0], a[:, 1])
    end = a + e
    span = np.remainder(np.arctan2(end[:, 0], end[:, 1]) - th_a + np.pi, 2 * np.pi) - np.pi
    lo = th_a + np.minimum(span, 0.0)
    hi = th_a + np.maximum(span, 0.0)
    # Intervals that cross the +-pi cut are split in two.
    wrap_hi, wrap_lo = hi > np.pi, lo < -np.pi
    seg = np.arange(lo.size)
    if not (wrap_hi.any() or wrap_lo.any()):  # the usual case: a scan in front of the camera
        return seg, lo, hi, num, e, kept
    seg = np.concatenate([seg, seg[wrap_hi], seg[wrap_lo]])
    lo = np.concatenate(
        [np.maximum(lo, -np.pi), np.full(wrap_hi.sum(), -np.pi), lo[wrap_lo] + 2 * np.pi]
    )
    hi = np.concatenate(
        [np.minimum(hi, np.pi), hi[wrap_hi] - 2 * np.pi, np.full(wrap_lo.sum(), np.pi)]
    )
    return seg, lo, hi, num, e, kept


def _expand(start: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(start[j] + 0, ..., start[j] + counts[j] - 1)`` for every ``j``, flattened, and the
    ``j`` of each entry."""
    which = np.repeat(np.arange(counts.size), counts)
    first = np.cumsum(counts) - counts
    return np.arange(which.size) - first[which] + start[which], which


def _scatter_nearest(best: np.ndarray, k: np.ndarray, depth: np.ndarray) -> None:
    """``best[k] = min(best[k], depth)`` over the positive depths, then 0 where none landed."""
    hit = depth > 0
    np.minimum.at(best, k[hit], depth[hit])
    best[~np.isfinite(best)] = 0.0
