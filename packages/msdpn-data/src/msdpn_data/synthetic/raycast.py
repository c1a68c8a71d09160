"""Vectorised ray casting against the synthetic scenes' analytic primitives.

Two primitive kinds cover every scene: solid boxes rotated about the vertical (yaw) and vertical
capped cylinders. A ray that starts inside a primitive ignores it (walls, floors and ceilings are
thin solid boxes, so a camera inside a room sees their inner faces from outside).

Camera rays all share one origin, so each primitive is intersected only with the pixels inside
its screen-space bounding rectangle (the projection of the primitive's bounding box, clipped at
the near plane); the work is then proportional to the primitives' projected area, not to
``pixels x primitives``. Laser beams (about a thousand) are cast against every primitive at once.

World frame: x, y horizontal, z up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from msdpn_core.camera import PinholeCamera

#: Smallest accepted ray parameter: hits closer than this (metres along a unit-depth ray) are
#: treated as the ray starting on or inside the surface.
EPS = 1e-4

_BOX_CORNERS = np.array(
    [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64
)
# The 12 edges of a box, as pairs of indices into _BOX_CORNERS (corners differing in one sign).
_BOX_EDGES = np.array(
    [(i, j) for i in range(8) for j in range(i + 1, 8) if np.abs(_BOX_CORNERS[i] - _BOX_CORNERS[j]).sum() == 2]
)


@dataclass(frozen=True, eq=False)
class Geometry:
    """The primitives of one scene; primitive ids are boxes first, then cylinders.

    Attributes:
        box_center: ``(B, 3)`` box centres, metres.
        box_half: ``(B, 3)`` half extents along the box's own axes, metres.
        box_yaw: ``(B,)`` rotation of each box about +z, radians.
        cyl_center: ``(C, 2)`` cylinder axis positions (x, y), metres.
        cyl_z: ``(C, 2)`` bottom and top heights, metres.
        cyl_radius: ``(C,)`` radii, metres.
        material: ``(B + C,)`` int material index of each primitive.
        zone: ``(B + C,)`` int room each primitive belongs to (its lamps light it), -1 = none.
    """

    box_center: np.ndarray
    box_half: np.ndarray
    box_yaw: np.ndarray
    cyl_center: np.ndarray
    cyl_z: np.ndarray
    cyl_radius: np.ndarray
    material: np.ndarray
    zone: np.ndarray

    @property
    def n_boxes(self) -> int:
        return int(self.box_yaw.size)

    @property
    def n_primitives(self) -> int:
        return int(self.box_yaw.size + self.cyl_radius.size)

    @cached_property
    def box_cos32(self) -> np.ndarray:
        return np.cos(self.box_yaw).astype(np.float32)

    @cached_property
    def box_sin32(self) -> np.ndarray:
        return np.sin(self.box_yaw).astype(np.float32)

    @cached_property
    def box_center32(self) -> np.ndarray:
        return self.box_center.astype(np.float32)

    @cached_property
    def box_half32(self) -> np.ndarray:
        return self.box_half.astype(np.float32)

    def z_span(self) -> np.ndarray:
        """``(B + C, 2)`` bottom and top height of each primitive, metres."""
        box = self.box_center[:, 2:3] + np.array([-1.0, 1.0]) * self.box_half[:, 2:3]
        return np.concatenate([box, self.cyl_z], axis=0)

    def corners(self) -> np.ndarray:
        """``(B + C, 8, 3)`` world corners of each primitive's bounding box, metres."""
        c, s = np.cos(self.box_yaw), np.sin(self.box_yaw)
        local = _BOX_CORNERS[None] * self.box_half[:, None, :]
        box = np.stack(
            [c[:, None] * local[..., 0] - s[:, None] * local[..., 1],
             s[:, None] * local[..., 0] + c[:, None] * local[..., 1],
             local[..., 2]], axis=-1,
        ) + self.box_center[:, None, :]
        half = np.concatenate([np.repeat(self.cyl_radius[:, None], 2, 1), np.diff(self.cyl_z, axis=1) / 2], 1)
        mid = np.concatenate([self.cyl_center, self.cyl_z.mean(1, keepdims=True)], 1)
        cyl = _BOX_CORNERS[None] * half[:, None, :] + mid[:, None, :]
        return np.concatenate([box, cyl], axis=0)


def _slab_t(o: tuple, half: np.ndarray, inv: tuple) -> np.ndarray:
    """Entry parameter into the box ``|x| <= half`` of rays from ``o`` with inverse directions
    ``inv`` (both in the box's frame), by the slab method; ``inf`` where missed."""
    t_near = t_far = None
    with np.errstate(invalid="ignore", over="ignore"):
        for a in range(3):
            t1 = (-half[..., a] - o[a]) * inv[a]
            t2 = (half[..., a] - o[a]) * inv[a]
            lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
            t_near = lo if t_near is None else np.maximum(t_near, lo)
            t_far = hi if t_far is None else np.minimum(t_far, hi)
    return np.where((t_near <= t_far) & (t_near > EPS), t_near, np.inf)


def _box_t(origin: np.ndarray, center: np.ndarray, half: np.ndarray, cos: np.ndarray, sin: np.ndarray,
           dx: np.ndarray, dy: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """Entry parameter of rays into yaw-rotated boxes, ``inf`` where missed.

    ``center``, ``half``, ``cos``, ``sin`` broadcast against the direction arrays ``dx, dy, dz``
    (e.g. ``(K, 1)`` boxes against ``(1, N)`` rays, or scalars against an ``(h, w)`` patch).
    """
    ox, oy = origin[0] - center[..., 0], origin[1] - center[..., 1]
    o = (cos * ox + sin * oy, -sin * ox + cos * oy, origin[2] - center[..., 2])
    with np.errstate(divide="ignore"):
        inv = (1.0 / (cos * dx + sin * dy), 1.0 / (-sin * dx + cos * dy), 1.0 / dz)
    return _slab_t(o, half, inv)


def _cylinder_t(origin: np.ndarray, center: np.ndarray, z: np.ndarray, radius: np.ndarray,
                dx: np.ndarray, dy: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """Entry parameter of rays into vertical capped cylinders, ``inf`` where missed."""
    ox, oy = origin[0] - center[..., 0], origin[1] - center[..., 1]
    z0, z1 = z[..., 0], z[..., 1]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a = dx * dx + dy * dy
        b = ox * dx + oy * dy
        c = ox * ox + oy * oy - radius * radius
        disc = b * b - a * c
        t_side = (-b - np.sqrt(disc)) / a
        zs = origin[2] + t_side * dz
        side_ok = (disc >= 0) & (t_side > EPS) & (zs >= z0) & (zs <= z1)
        best = np.where(side_ok, t_side, np.inf)
        for plane, outside in ((z1, origin[2] > z1), (z0, origin[2] < z0)):
            t_cap = (plane - origin[2]) / dz
            rx, ry = ox + t_cap * dx, oy + t_cap * dy
            cap_ok = outside & (t_cap > EPS) & (rx * rx + ry * ry <= radius * radius)
            best = np.where(cap_ok & (t_cap < best), t_cap, best)
    return best


def cast_rays(geometry: Geometry, origin: np.ndarray, dirs: np.ndarray,
              prims: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of rays from one origin against many primitives at once.

    Args:
        geometry: the scene.
        origin: ``(3,)`` world origin, metres.
        dirs: ``(N, 3)`` world directions (any length; ``t`` is in units of that length).
        prims: ids of the primitives to test (default: all), e.g. only those a level laser's
            plane can meet.

    Returns:
        ``t`` ``(N,)`` float64 ray parameter of the nearest hit (``inf`` = none) and ``prim``
        ``(N,)`` int64 primitive id (``-1`` = none).
    """
    g = geometry
    ids = np.arange(g.n_primitives) if prims is None else np.asarray(prims, dtype=np.int64)
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(dirs, dtype=np.float64)
    dx, dy, dz = d[None, :, 0], d[None, :, 1], d[None, :, 2]
    boxes, cyls = ids[ids < g.n_boxes], ids[ids >= g.n_boxes] - g.n_boxes
    parts = [np.full((1, d.shape[0]), np.inf)]
    if boxes.size:
        yaw = g.box_yaw[boxes, None]
        parts.append(_box_t(o, g.box_center[boxes, None, :], g.box_half[boxes, None, :],
                            np.cos(yaw), np.sin(yaw), dx, dy, dz))
    if cyls.size:
        parts.append(_cylinder_t(o, g.cyl_center[cyls, None, :], g.cyl_z[cyls, None, :],
                                 g.cyl_radius[cyls, None], dx, dy, dz))
    t_all = np.concatenate(parts, axis=0)
    k = np.argmin(t_all, axis=0)
    t = t_all[k, np.arange(d.shape[0])]
    order = np.concatenate([[-1], boxes, cyls + g.n_boxes])
    return t, np.where(np.isfinite(t), order[k], -1)


def screen_rects(geometry: Geometry, cam_to_world_r: np.ndarray, cam_origin: np.ndarray,
                 camera: PinholeCamera, near: float = 0.01) -> np.ndarray:
    """Pixel rectangle each primitive can cover: the projection of its bounding box after
    clipping at the near plane.

    Args:
        cam_to_world_r: ``(3, 3)`` rotation of camera-frame vectors into the world.
        cam_origin: ``(3,)`` camera centre in the world, metres.

    Returns:
        ``(B + C, 4)`` int64 ``(v0, v1, u0, u1)``, half-open and clipped to the image; empty
        (``v0 >= v1`` or ``u0 >= u1``) where the primitive is out of view.
    """
    pc = (geometry.corners() - cam_origin) @ cam_to_world_r  # camera-frame corners (K, 8, 3)
    a, b = pc[:, _BOX_EDGES[:, 0]], pc[:, _BOX_EDGES[:, 1]]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (near - a[..., 2]) / (b[..., 2] - a[..., 2])
    crossing = (s > 0) & (s < 1)
    cut = a + np.where(crossing, s, np.nan)[..., None] * (b - a)
    pts = np.concatenate([np.where((pc[..., 2] >= near)[..., None], pc, np.nan), cut], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        xn, yn = pts[..., 0] / pts[..., 2], pts[..., 1] / pts[..., 2]
    u = camera.fx * xn + camera.skew * yn + camera.cx
    v = camera.fy * yn + camera.cy
    fin = np.isfinite(u) & np.isfinite(v)
    seen = fin.any(axis=1)
    bound = 4.0 * max(camera.width, camera.height)  # far outside the image, still finite
    u, v = np.clip(u, -bound, bound), np.clip(v, -bound, bound)
    lo_u = np.clip(np.floor(np.where(fin, u, bound).min(1)) - 1, 0, camera.width)
    hi_u = np.clip(np.ceil(np.where(fin, u, -bound).max(1)) + 2, 0, camera.width)
    lo_v = np.clip(np.floor(np.where(fin, v, bound).min(1)) - 1, 0, camera.height)
    hi_v = np.clip(np.ceil(np.where(fin, v, -bound).max(1)) + 2, 0, camera.height)
    rects = np.stack([lo_v, hi_v, lo_u, hi_u], axis=1).astype(np.int64)
    rects[~seen] = 0
    return rects


def cast_camera(geometry: Geometry, camera: PinholeCamera, cam_to_world_r: np.ndarray,
                cam_origin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray-cast every pixel centre of a camera.

    Args:
        geometry: the scene.
        camera: intrinsics and image size.
        cam_to_world_r: ``(3, 3)`` rotation from camera frame (x right, y down, z forward) to world.
        cam_origin: ``(3,)`` camera centre in the world, metres.

    Returns:
        ``depth`` ``(H, W)`` float32 camera-z depth in metres (``inf`` = no hit), ``prim``
        ``(H, W)`` int32 primitive id (``-1`` = none), and ``dirs`` ``(H, W, 3)`` float32 world
        ray directions scaled to unit camera depth (hit point = origin + depth * dir).
    """
    dirs = (camera.pixel_rays() @ np.asarray(cam_to_world_r).T).astype(np.float32)
    dx, dy, dz = dirs[..., 0], dirs[..., 1], dirs[..., 2]
    with np.errstate(divide="ignore"):
        inv = 1.0 / dirs  # shared by every box that is not rotated (walls, floors, ...)
    o = np.asarray(cam_origin, dtype=np.float64)
    depth = np.full(camera.size, np.inf, dtype=np.float32)
    prim = np.full(camera.size, -1, dtype=np.int32)
    rects = screen_rects(geometry, cam_to_world_r, o, camera)
    g = geometry
    for k in np.flatnonzero((rects[:, 1] > rects[:, 0]) & (rects[:, 3] > rects[:, 2])):
        v0, v1, u0, u1 = rects[k]
        win = (slice(v0, v1), slice(u0, u1))
        if k < g.n_boxes and g.box_yaw[k] == 0.0:
            t = _slab_t(o - g.box_center[k], g.box_half[k], (inv[win + (0,)], inv[win + (1,)], inv[win + (2,)]))
        elif k < g.n_boxes:
            t = _box_t(o, g.box_center[k], g.box_half[k], np.cos(g.box_yaw[k]), np.sin(g.box_yaw[k]),
                       dx[win], dy[win], dz[win])
        else:
            c = k - g.n_boxes
            t = _cylinder_t(o, g.cyl_center[c], g.cyl_z[c], g.cyl_radius[c], dx[win], dy[win], dz[win])
        closer = t < depth[win]
        np.copyto(depth[win], t, where=closer, casting="unsafe")
        np.copyto(prim[win], k, where=closer)
    return depth, prim, dirs


@dataclass(frozen=True)
class Surface:
    """What shading needs at each hit.

    Attributes:
        point: ``(N, 3)`` float32 world hit points, metres.
        normal: ``(N, 3)`` float32 unit outward normals, world frame.
        uv: ``(N, 2)`` float32 surface coordinates in metres (along the face's two axes).
        face: ``(N,)`` uint32 face id within the primitive (0..5 for boxes, 0 side / 1 cap).
    """

    point: np.ndarray
    normal: np.ndarray
    uv: np.ndarray
    face: np.ndarray


def surface_at(geometry: Geometry, points: np.ndarray, prim: np.ndarray) -> Surface:
    """Normals and surface coordinates at hit points.

    Args:
        points: ``(N, 3)`` world hit points, metres.
        prim: ``(N,)`` primitive ids (all valid, ``>= 0``).
    """
    g = geometry
    p = np.asarray(points, dtype=np.float32)
    n = np.zeros_like(p)
    uv = np.zeros((p.shape[0], 2), dtype=np.float32)
    face = np.zeros(p.shape[0], dtype=np.uint32)
    if g.n_boxes:
        # Every hit through the box formula (cheap, no gathers of subsets); cylinders overwrite.
        k = np.minimum(prim, g.n_boxes - 1)
        c, s = g.box_cos32[k], g.box_sin32[k]
        rel = p - g.box_center32[k]
        loc = (c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2])
        half = g.box_half32[k]
        q = [np.abs(loc[a]) / half[:, a] for a in range(3)]
        on_x = (q[0] >= q[1]) & (q[0] >= q[2])
        on_z = ~on_x & (q[2] >= q[1])
        on_y = ~on_x & ~on_z
        sign = [np.where(on, np.sign(loc[a]), 0).astype(np.float32) for a, on in enumerate((on_x, on_y, on_z))]
        n[:, 0] = c * sign[0] - s * sign[1]
        n[:, 1] = s * sign[0] + c * sign[1]
        n[:, 2] = sign[2]
        corner = [loc[a] + half[:, a] for a in range(3)]  # from the box's lower corner
        uv[:, 0] = np.where(on_x, corner[1], corner[0])
        uv[:, 1] = np.where(on_z, corner[1], corner[2])
        axis = on_y.astype(np.uint32) + 2 * on_z.astype(np.uint32)
        face[:] = 2 * axis + (sign[0] + sign[1] + sign[2] > 0)
    cyl = np.flatnonzero(prim >= g.n_boxes)
    if cyl.size:
        k = prim[cyl] - g.n_boxes
        rel = p[cyl] - np.concatenate([g.cyl_center[k], np.zeros((k.size, 1))], 1).astype(np.float32)
        r = g.cyl_radius[k].astype(np.float32)
        z0, z1 = g.cyl_z[k, 0], g.cyl_z[k, 1]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        # On a cap the height residual is smaller than the radial one.
        cap = np.minimum(np.abs(rel[:, 2] - z0), np.abs(rel[:, 2] - z1)) < np.abs(dist - r)
        up = np.where(rel[:, 2] > (z0 + z1) / 2, 1.0, -1.0)
        inv = 1.0 / np.maximum(dist, 1e-6)
        n[cyl] = np.where(cap[:, None], np.stack([0 * r, 0 * r, up], 1),
                          np.stack([rel[:, 0] * inv, rel[:, 1] * inv, 0 * r], 1))
        uv[cyl] = np.where(cap[:, None], rel[:, :2], np.stack([np.arctan2(rel[:, 1], rel[:, 0]) * r, rel[:, 2]], 1))
        face[cyl] = cap
    return Surface(p, n, uv, face)
