"""Assembling a scene: primitives, per-surface materials, and free-space bookkeeping.

Materials are drawn per surface from a role's palette (walls, floors, furniture, facades, ...):
random hue, saturation and value within the role's range and a random pattern, so a surface's
colour says nothing about its distance.
"""

from __future__ import annotations

import colorsys
import hashlib
from dataclasses import dataclass

import numpy as np

from msdpn_data.synthetic.raycast import Geometry
from msdpn_data.synthetic.shading import Lighting, Materials, Pattern
from msdpn_data.synthetic.trajectory import Trajectory

P = Pattern
#: role -> (patterns to choose from, hue range, saturation range, value range, scale range m)
ROLES: dict[str, tuple[tuple[Pattern, ...], tuple[float, float], tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "wall": ((P.PLAIN, P.NOISE, P.NOISE, P.BRICKS, P.TILES), (0, 1), (0.02, 0.35), (0.45, 0.95), (0.25, 1.5)),
    "floor": ((P.TILES, P.PLANKS, P.NOISE), (0, 1), (0.05, 0.55), (0.25, 0.8), (0.15, 0.7)),
    "ceiling": ((P.PLAIN, P.TILES, P.NOISE), (0, 1), (0.0, 0.1), (0.7, 0.95), (0.5, 1.2)),
    "furniture": ((P.PLAIN, P.NOISE, P.PLANKS), (0, 1), (0.0, 0.7), (0.12, 0.9), (0.1, 0.6)),
    "box": ((P.PLAIN, P.NOISE, P.PLANKS), (0.04, 0.14), (0.2, 0.8), (0.3, 0.85), (0.1, 0.5)),
    "pillar": ((P.PLAIN, P.NOISE, P.TILES), (0, 1), (0.0, 0.3), (0.4, 0.95), (0.3, 1.0)),
    "facade": ((P.BRICKS, P.WINDOWS, P.WINDOWS, P.NOISE, P.TILES), (0, 1), (0.05, 0.5), (0.3, 0.9), (1.0, 4.0)),
    "car": ((P.PLAIN, P.PLAIN, P.NOISE), (0, 1), (0.0, 0.8), (0.08, 0.9), (0.5, 2.0)),
    "glass": ((P.PLAIN,), (0.5, 0.7), (0.0, 0.3), (0.05, 0.25), (1.0, 1.0)),
    "tyre": ((P.PLAIN,), (0, 1), (0.0, 0.1), (0.03, 0.12), (1.0, 1.0)),
    "road": ((P.ROAD,), (0, 1), (0.0, 0.1), (0.15, 0.35), (1.0, 3.0)),
    "sidewalk": ((P.TILES, P.NOISE), (0, 1), (0.0, 0.15), (0.45, 0.8), (0.3, 0.8)),
    "pole": ((P.PLAIN, P.NOISE), (0, 1), (0.0, 0.4), (0.15, 0.7), (0.3, 1.0)),
    "trunk": ((P.NOISE,), (0.05, 0.1), (0.3, 0.6), (0.15, 0.4), (0.1, 0.3)),
    "canopy": ((P.NOISE,), (0.2, 0.4), (0.4, 0.8), (0.2, 0.6), (0.2, 0.6)),
}


def _linear(rgb: tuple[float, float, float]) -> np.ndarray:
    return np.asarray(rgb, dtype=np.float64) ** 2.2


class SceneBuilder:
    """Collects primitives and materials, then freezes them into arrays."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self._boxes: list[tuple[float, ...]] = []
        self._cyls: list[tuple[float, ...]] = []
        self._box_mat: list[int] = []
        self._cyl_mat: list[int] = []
        self._mats: list[tuple[np.ndarray, np.ndarray, int, float, float, int]] = []
        self._box_zone: list[int] = []
        self._cyl_zone: list[int] = []
        #: The zone (room) the primitives added next belong to; -1 = none.
        self.zone = -1

    def material(self, role: str, *, param: float = 0.0) -> int:
        """Draw a new material from ``role``'s palette; returns its id."""
        patterns, hue, sat, val, scale = ROLES[role]
        r = self.rng
        pattern = patterns[r.integers(len(patterns))]
        h, s, v = r.uniform(*hue), r.uniform(*sat), r.uniform(*val)
        a = _linear(colorsys.hsv_to_rgb(h, s, v))
        if pattern in (P.TILES, P.BRICKS):  # grout / mortar: a grey far from the main colour
            b = _linear((r.uniform(0.55, 0.9) if v < 0.55 else r.uniform(0.1, 0.4),) * 3)
        elif pattern == P.WINDOWS:
            b = _linear(colorsys.hsv_to_rgb(r.uniform(0.5, 0.65), r.uniform(0.1, 0.4), r.uniform(0.05, 0.3)))
            param = r.uniform(0.9, 1.3)  # storey height / window spacing
        elif pattern == P.ROAD:
            b = _linear((0.9, 0.9, 0.85) if r.random() < 0.7 else (0.9, 0.75, 0.2))
        else:
            b = _linear(colorsys.hsv_to_rgb((h + r.uniform(-0.05, 0.05)) % 1, s, np.clip(v + r.uniform(-0.3, 0.3), 0, 1)))
        period = r.uniform(*scale)
        if pattern == P.BRICKS and role != "facade":  # real bricks; facades use large blocks
            period = r.uniform(0.22, 0.4)
        self._mats.append((a, b, int(pattern), float(period), float(param), int(r.integers(2**31))))
        return len(self._mats) - 1

    def box(self, lo: tuple[float, float, float], hi: tuple[float, float, float], material: int) -> None:
        """An axis-aligned box from corner ``lo`` to corner ``hi``, metres."""
        lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
        self.oriented_box((lo_a[:2] + hi_a[:2]) / 2, lo_a[2], hi_a[2], hi_a[:2] - lo_a[:2], 0.0, material)

    def oriented_box(self, center_xy: np.ndarray, z0: float, z1: float, size_xy: np.ndarray,
                     yaw: float, material: int) -> None:
        """A box standing on ``z0``, ``size_xy`` along its own axes, rotated by ``yaw`` about +z."""
        cx, cy = (float(c) for c in center_xy)
        sx, sy = (float(s) for s in size_xy)
        self._boxes.append((cx, cy, (z0 + z1) / 2, sx / 2, sy / 2, (z1 - z0) / 2, float(yaw)))
        self._box_mat.append(material)
        self._box_zone.append(self.zone)

    def cylinder(self, center_xy: np.ndarray, z0: float, z1: float, radius: float, material: int) -> None:
        """A vertical capped cylinder."""
        self._cyls.append((float(center_xy[0]), float(center_xy[1]), z0, z1, radius))
        self._cyl_mat.append(material)
        self._cyl_zone.append(self.zone)

    def build(self, name: str, family: str, lighting: Lighting, trajectories: list[Trajectory]) -> Scene:
        b = np.asarray(self._boxes, dtype=np.float64).reshape(-1, 7)
        c = np.asarray(self._cyls, dtype=np.float64).reshape(-1, 5)
        geometry = Geometry(
            box_center=b[:, 0:3].copy(), box_half=b[:, 3:6].copy(), box_yaw=b[:, 6].copy(),
            cyl_center=c[:, 0:2].copy(), cyl_z=c[:, 2:4].copy(), cyl_radius=c[:, 4].copy(),
            material=np.asarray(self._box_mat + self._cyl_mat, dtype=np.int64),
            zone=np.asarray(self._box_zone + self._cyl_zone, dtype=np.int64),
        )
        m = self._mats
        materials = Materials(
            color_a=np.stack([x[0] for x in m]).astype(np.float32),
            color_b=np.stack([x[1] for x in m]).astype(np.float32),
            pattern=np.asarray([x[2] for x in m], dtype=np.int64),
            scale=np.asarray([x[3] for x in m], dtype=np.float32),
            param=np.asarray([x[4] for x in m], dtype=np.float32),
            seed=np.asarray([x[5] for x in m], dtype=np.uint32),
        )
        return Scene(name, family, geometry, materials, lighting, tuple(trajectories))


@dataclass(frozen=True, eq=False)
class Scene:
    """One synthetic scene and the rig trajectories of its sequences."""

    name: str
    family: str
    geometry: Geometry
    materials: Materials
    lighting: Lighting
    trajectories: tuple[Trajectory, ...]

    def digest(self) -> str:
        """A short hash of the scene's geometry (identifies the scene across splits)."""
        g = self.geometry
        h = hashlib.sha256()
        for a in (g.box_center, g.box_half, g.box_yaw, g.cyl_center, g.cyl_z, g.cyl_radius):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()[:16]


class FreeSpace:
    """Keeps furniture off the rig's paths, out of doorways and out of each other.

    Footprints are tested as yaw-rotated rectangles against the keep-clear points, and as
    bounding circles against each other.
    """

    def __init__(self, keep_clear: np.ndarray, clearance: float) -> None:
        self.keep = np.asarray(keep_clear, dtype=np.float64).reshape(-1, 2)
        self.clearance = clearance
        self._placed: list[tuple[float, float, float]] = []

    def try_place(self, center: np.ndarray, size_xy: np.ndarray, yaw: float) -> bool:
        """Reserve the footprint if it is free; returns whether it was."""
        c, s = np.cos(yaw), np.sin(yaw)
        rel = self.keep - center
        lx, ly = c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]
        half = np.asarray(size_xy) / 2 + self.clearance
        if np.any((np.abs(lx) < half[0]) & (np.abs(ly) < half[1])):
            return False
        radius = float(np.hypot(*size_xy)) / 2
        for px, py, pr in self._placed:
            if np.hypot(center[0] - px, center[1] - py) < radius + pr + 0.05:
                return False
        self._placed.append((float(center[0]), float(center[1]), radius))
        return True
