"""The scene families: indoor floors (the default) and streets.

Indoor: a corridor with rooms of varying size on one or both sides, joined by doorways (and some
rooms to their neighbours), with floors, ceilings, walls, cabinets, boxes, tables and pillars,
lit by ceiling lamps. Street: a road with sidewalks, building facades with gaps, parked and
stopped cars, poles and trees, under a sun and a sky, with depths to about 80 m.

Each family first lays out the fixed structure, then draws the sequences' trajectories in free
space, then places the movable objects off those paths. Every wall belongs to the room it faces
(a partition is two half-thickness walls), so each face has its room's material.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from msdpn_data.synthetic.builder import FreeSpace, Scene, SceneBuilder
from msdpn_data.synthetic.shading import Lighting
from msdpn_data.synthetic.trajectory import points_in_rect, walk

FAMILIES = ("indoor", "street")
#: Valid ground-truth depth per family, metres (the store's depth_range).
DEPTH_RANGE = {"indoor": (0.1, 20.0), "street": (0.1, 80.0)}
#: The unit metrics are reported in, per family.
DEPTH_UNITS = {"indoor": "mm", "street": "m"}

WALL = 0.16  # wall thickness, metres (each side of a partition owns half)


@dataclass
class _Zone:
    """A rectangular room or corridor: ``rect = (x0, x1, y0, y1)`` and its doorways per side
    (``"S" "N" "W" "E"``) as ``(a, b)`` spans along that side."""

    rect: tuple[float, float, float, float]
    kind: str
    doors: dict[str, list[tuple[float, float]]] = field(default_factory=lambda: {s: [] for s in "SNWE"})

    @property
    def area(self) -> float:
        x0, x1, y0, y1 = self.rect
        return (x1 - x0) * (y1 - y0)

    def interior(self, margin: float) -> tuple[float, float, float, float]:
        x0, x1, y0, y1 = self.rect
        m = WALL / 2 + margin
        return x0 + m, x1 - m, y0 + m, y1 - m


def _split(rng: np.random.Generator, length: float, lo: float, hi: float) -> np.ndarray:
    """Cut ``[0, length]`` into pieces of about ``[lo, hi]``; returns the ``(k + 1,)`` cuts."""
    widths = []
    while sum(widths) < length:
        widths.append(rng.uniform(lo, hi))
    if len(widths) > 1 and sum(widths) - length > widths[-1] / 2:
        widths.pop()
    cuts = np.concatenate([[0.0], np.cumsum(widths)])
    return cuts * (length / cuts[-1])


def _walls(b: SceneBuilder, zone: _Zone, height: float, door_top: float, material: int) -> None:
    """The zone's four half-thickness walls, with gaps and lintels at its doorways."""
    x0, x1, y0, y1 = zone.rect
    h = WALL / 2
    sides = {"S": (x0, x1, (y0, y0 + h)), "N": (x0, x1, (y1 - h, y1)),
             "W": (y0, y1, (x0, x0 + h)), "E": (y0, y1, (x1 - h, x1))}
    for side, (a, bnd, (c0, c1)) in sides.items():
        spans, start = [], a
        for d0, d1 in sorted(zone.doors[side]):
            spans.append((start, d0, 0.0))
            spans.append((d0, d1, door_top))
            start = d1
        spans.append((start, bnd, 0.0))
        for s0, s1, z0 in spans:
            if s1 - s0 < 1e-6:
                continue
            lo, hi = ((s0, c0, z0), (s1, c1, height)) if side in "SN" else ((c0, s0, z0), (c1, s1, height))
            b.box(lo, hi, material)


def _door_span(rng: np.random.Generator, a: float, b: float) -> tuple[float, float] | None:
    """A doorway 0.9-1.5 m wide inside ``[a, b]``, kept 0.3 m from its ends."""
    width = rng.uniform(0.9, 1.5)
    if b - a < width + 0.6:
        return None
    mid = rng.uniform(a + 0.3 + width / 2, b - 0.3 - width / 2)
    return mid - width / 2, mid + width / 2


def _door_points(zones: list[_Zone]) -> np.ndarray:
    """Points just inside each doorway, on both sides, that furniture must leave free."""
    pts = []
    for z in zones:
        x0, x1, y0, y1 = z.rect
        for side, spans in z.doors.items():
            for a, b in spans:
                m = (a + b) / 2
                for off in (-0.7, -0.2, 0.2, 0.7):
                    pts.append({"S": (m, y0 + off), "N": (m, y1 + off), "W": (x0 + off, m), "E": (x1 + off, m)}[side])
    return np.asarray(pts, dtype=np.float64).reshape(-1, 2)


def indoor_scene(rng: np.random.Generator, name: str, lengths: list[int]) -> Scene:
    """An indoor floor with one trajectory per entry of ``lengths`` (frames)."""
    b = SceneBuilder(rng)
    height = rng.uniform(2.5, 3.4)
    door_top = min(rng.uniform(2.0, 2.3), height - 0.2)
    wc, lc = rng.uniform(1.8, 3.2), rng.uniform(12.0, 26.0)
    corridor = _Zone((0.0, lc, -wc / 2, wc / 2), "corridor")
    zones = [corridor]
    for side in (1, -1):
        if side == -1 and rng.random() < 0.35:
            continue
        cuts = _split(rng, lc, 3.0, 8.0)
        row = []
        for x0, x1 in zip(cuts[:-1], cuts[1:], strict=True):
            depth = rng.uniform(3.0, 9.0)
            y0, y1 = (wc / 2, wc / 2 + depth) if side == 1 else (-wc / 2 - depth, -wc / 2)
            room = _Zone((float(x0), float(x1), y0, y1), "room")
            span = _door_span(rng, x0, x1)
            if span is not None:
                room.doors["S" if side == 1 else "N"].append(span)
                corridor.doors["N" if side == 1 else "S"].append(span)
            row.append(room)
        for left, right in zip(row[:-1], row[1:], strict=True):
            if rng.random() < 0.35:
                shared = (wc / 2, wc / 2 + min(left.rect[3] - left.rect[2], right.rect[3] - right.rect[2]))
                if side == -1:
                    shared = (-shared[1], -shared[0])
                span = _door_span(rng, *shared)
                if span is not None:
                    left.doors["E"].append(span)
                    right.doors["W"].append(span)
        zones += row

    ceiling = b.material("ceiling")
    lamps = []
    for i, z in enumerate(zones):
        b.zone = i
        x0, x1, y0, y1 = z.rect
        b.box((x0, y0, -0.1), (x1, y1, 0.0), b.material("floor"))
        b.box((x0, y0, height), (x1, y1, height + 0.1), ceiling)
        _walls(b, z, height, door_top, b.material("wall"))
        n_lamps = max(1, int((x1 - x0) / 5.0)) if z.kind == "corridor" else 1 + int(z.area > 30)
        along = np.linspace(x0, x1, n_lamps + 2)[1:-1]
        for x in along:
            lamps.append((x, rng.uniform(y0 + 0.3 * (y1 - y0), y1 - 0.3 * (y1 - y0)), height - 0.25,
                          rng.uniform(3.0, 9.0) * (1.0 if z.kind == "room" else 0.7), i))

    trajectories = []
    for n in lengths:
        step = rng.uniform(0.08, 0.16)
        rooms = [z for z in zones if z.kind == "room"]
        if rng.random() < 0.4 or not rooms:
            x0, x1, y0, y1 = corridor.interior(0.45)
            span = min(x1 - x0, n * step * rng.uniform(1.1, 1.6))
            start = rng.uniform(x0, x1 - span)
            xs = np.linspace(start, start + span, 6)
            ctrl = np.stack([xs, rng.uniform(y0, y1, 6)], 1)
            if rng.random() < 0.5:
                ctrl = ctrl[::-1]
        else:
            room = rooms[rng.integers(len(rooms))]
            ctrl = points_in_rect(rng, 6, room.interior(0.6))
        trajectories.append(walk(ctrl, n, step, rng))

    keep = np.concatenate([t.xy for t in trajectories] + [_door_points(zones)])
    free = FreeSpace(keep, clearance=0.45)
    for i, z in enumerate(zones):
        b.zone = i
        _furnish(b, rng, z, height, free)

    lighting = Lighting(
        ambient=float(rng.uniform(0.12, 0.3)),
        lamp_pos=np.asarray([lamp[:3] for lamp in lamps]), lamp_power=np.asarray([lamp[3] for lamp in lamps]),
        lamp_zone=np.asarray([lamp[4] for lamp in lamps], dtype=np.int64),
        sun_dir=np.zeros(3), sun_power=0.0, sky=np.zeros((2, 3)),
    )
    return b.build(name, "indoor", lighting, trajectories)


def _furnish(b: SceneBuilder, rng: np.random.Generator, zone: _Zone, height: float, free: FreeSpace) -> None:
    """Cabinets against the walls, boxes, tables and pillars, off the paths and doorways."""
    x0, x1, y0, y1 = zone.interior(0.02)
    room = zone.kind == "room"
    big = zone.area > 20

    def place(size: np.ndarray, yaw: float, center: np.ndarray | None = None, tries: int = 12) -> np.ndarray | None:
        c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
        ext = np.array([c * size[0] + s * size[1], s * size[0] + c * size[1]]) / 2
        if ext[0] * 2 >= x1 - x0 or ext[1] * 2 >= y1 - y0:
            return None
        for _ in range(tries if center is None else 1):
            p = center if center is not None else np.array(
                [rng.uniform(x0 + ext[0], x1 - ext[0]), rng.uniform(y0 + ext[1], y1 - ext[1])])
            if free.try_place(p, size, yaw):
                return p
        return None

    # Cabinets and shelves, backs to a wall.
    for _ in range(rng.integers(0, 4) if room else rng.integers(0, 3)):
        w, d, h = rng.uniform(0.6, 2.2), rng.uniform(0.35, 0.65), rng.uniform(0.7, 2.2)
        side = rng.integers(4)
        yaw = 0.0 if side < 2 else np.pi / 2
        if side < 2:
            lo, hi = x0 + w / 2, x1 - w / 2
            centers = np.array([rng.uniform(lo, hi), (y0 + d / 2) if side == 0 else (y1 - d / 2)]) if hi > lo else None
        else:
            lo, hi = y0 + w / 2, y1 - w / 2
            centers = np.array([(x0 + d / 2) if side == 2 else (x1 - d / 2), rng.uniform(lo, hi)]) if hi > lo else None
        if centers is not None and place(np.array([w, d]), yaw, centers) is not None:
            b.oriented_box(centers, 0.0, h, np.array([w, d]), yaw, b.material("furniture"))

    # Loose boxes, some stacked.
    for _ in range(rng.integers(0, 5) if room else rng.integers(0, 3)):
        size = rng.uniform(0.3, 1.1, 2)
        h, yaw = rng.uniform(0.25, 1.2), rng.uniform(0, np.pi)
        p = place(size, yaw)
        if p is None:
            continue
        b.oriented_box(p, 0.0, h, size, yaw, b.material("box"))
        if rng.random() < 0.3:
            top = size * rng.uniform(0.5, 0.9)
            b.oriented_box(p + rng.uniform(-0.05, 0.05, 2), h, h + rng.uniform(0.2, 0.6), top,
                           yaw + rng.uniform(-0.4, 0.4), b.material("box"))

    # Tables: rectangular on four legs, or round on one.
    for _ in range(rng.integers(0, 2 + int(big)) if room else 0):
        top_z = rng.uniform(0.7, 0.78)
        mat = b.material("furniture")
        if rng.random() < 0.3:
            r = rng.uniform(0.4, 0.7)
            p = place(np.array([2 * r, 2 * r]), 0.0)
            if p is not None:
                b.cylinder(p, top_z - 0.04, top_z, r, mat)
                b.cylinder(p, 0.0, top_z - 0.04, 0.05, mat)
                b.cylinder(p, 0.0, 0.03, r * 0.6, mat)
            continue
        size, yaw = np.array([rng.uniform(0.8, 2.0), rng.uniform(0.6, 1.1)]), rng.choice([0.0, np.pi / 2, rng.uniform(0, np.pi)])
        p = place(size, yaw)
        if p is None:
            continue
        b.oriented_box(p, top_z - 0.04, top_z, size, yaw, mat)
        c, s = np.cos(yaw), np.sin(yaw)
        for sx in (-1, 1):
            for sy in (-1, 1):
                lx, ly = sx * (size[0] / 2 - 0.06), sy * (size[1] / 2 - 0.06)
                b.oriented_box(p + np.array([c * lx - s * ly, s * lx + c * ly]), 0.0, top_z - 0.04,
                               np.array([0.05, 0.05]), yaw, mat)

    # Pillars, floor to ceiling.
    if rng.random() < (0.5 if big else 0.15):
        mat = b.material("pillar")
        for _ in range(rng.integers(1, 3)):
            if rng.random() < 0.5:
                r = rng.uniform(0.15, 0.35)
                p = place(np.array([2 * r, 2 * r]), 0.0)
                if p is not None:
                    b.cylinder(p, 0.0, height, r, mat)
            else:
                w = rng.uniform(0.3, 0.6)
                p = place(np.array([w, w]), 0.0)
                if p is not None:
                    b.oriented_box(p, 0.0, height, np.array([w, w]), 0.0, mat)


def street_scene(rng: np.random.Generator, name: str, lengths: list[int]) -> Scene:
    """A street with one trajectory per entry of ``lengths`` (frames)."""
    b = SceneBuilder(rng)
    wr, ws = rng.uniform(3.5, 7.0), rng.uniform(2.0, 4.5)
    x_end = rng.uniform(90.0, 170.0)
    x_start = -rng.uniform(30.0, 80.0)
    curb = 0.12
    half = 400.0
    b.box((-half, -half, -0.2), (half, half, 0.0), b.material("road", param=half))
    for side in (1, -1):
        inner, outer = wr, wr + ws
        y0, y1 = (inner, outer) if side == 1 else (-outer, -inner)
        b.box((x_start - 10, y0, 0.0), (x_end + 10, y1, curb), b.material("sidewalk"))
        x = x_start
        while x < x_end:
            width = rng.uniform(8.0, 30.0)
            if rng.random() < 0.15:  # an alley, with a building further back
                gap = rng.uniform(4.0, 10.0)
                back = outer + rng.uniform(12.0, 25.0)
                lo, hi = (back, back + 10) if side == 1 else (-back - 10, -back)
                b.box((x, lo, 0.0), (x + gap, hi, rng.uniform(6, 25)), b.material("facade"))
                x += gap
                continue
            setback = rng.uniform(0.0, 2.5)
            depth = rng.uniform(8.0, 15.0)
            near = outer + setback
            lo, hi = (near, near + depth) if side == 1 else (-near - depth, -near)
            b.box((x, lo, 0.0), (min(x + width, x_end), hi, rng.uniform(6.0, 28.0)), b.material("facade"))
            if setback > 0.05:  # the forecourt, paved like the sidewalk
                f0, f1 = (outer, near) if side == 1 else (-near, -outer)
                b.box((x, f0, 0.0), (min(x + width, x_end), f1, curb), b.material("sidewalk"))
            x += width
    for x_wall, facing in ((x_end, 1), (x_start, -1)):  # buildings closing both ends of the street
        x0, x1 = (x_wall, x_wall + 12) if facing == 1 else (x_wall - 12, x_wall)
        for y in np.arange(-60.0, 60.0, 20.0):
            b.box((x0, y, 0.0), (x1, y + 20, rng.uniform(8.0, 30.0)), b.material("facade"))

    trajectories = []
    for n in lengths:
        step = rng.uniform(0.3, 0.8)
        span = n * step * rng.uniform(1.1, 1.4)
        start = rng.uniform(x_start + 15, max(x_start + 16, x_end - 15 - span))
        xs = np.linspace(start, start + span, 6)
        if rng.random() < 0.7 or ws < 2.6:
            lateral = (-(wr - 2.7), wr - 2.7)
        else:
            s = rng.choice([-1, 1])
            lateral = tuple(sorted((s * (wr + 0.9), s * (wr + ws - 0.6))))
        ctrl = np.stack([xs, rng.uniform(*lateral, 6)], 1)
        if rng.random() < 0.5:
            ctrl = ctrl[::-1]
        trajectories.append(walk(ctrl, n, step, rng, pan_deg=(0.0, 20.0)))

    free = FreeSpace(np.concatenate([t.xy for t in trajectories]), clearance=0.8)
    for side in (1, -1):
        x = x_start + rng.uniform(0, 6)
        while x < x_end:  # parked cars along the kerb
            length = rng.uniform(3.8, 4.8)
            if rng.random() < 0.7:
                _car(b, rng, free, np.array([x + length / 2, side * (wr - 1.1)]), length)
            x += length + rng.uniform(0.8, 8.0)
        x = x_start + rng.uniform(0, 10)
        while x < x_end:  # street lights and poles
            r = rng.uniform(0.05, 0.12)
            p = np.array([x, side * (wr + 0.35)])
            if free.try_place(p, np.array([2 * r, 2 * r]), 0.0):
                b.cylinder(p, curb, rng.uniform(3.0, 8.0), r, b.material("pole"))
            x += rng.uniform(12.0, 30.0)
        if rng.random() < 0.6 and ws > 2.4:
            x = x_start + rng.uniform(0, 10)
            while x < x_end:  # trees
                p = np.array([x, side * (wr + ws * 0.6)])
                trunk, top = rng.uniform(2.0, 3.5), rng.uniform(5.0, 8.0)
                crown = rng.uniform(1.0, 2.2)
                if free.try_place(p, np.array([2 * crown, 2 * crown]), 0.0):
                    b.cylinder(p, curb, trunk + 0.3, rng.uniform(0.12, 0.25), b.material("trunk"))
                    b.cylinder(p, trunk, top, crown, b.material("canopy"))
                x += rng.uniform(8.0, 20.0)
    for _ in range(rng.integers(0, 5)):  # cars stopped in the lanes
        p = np.array([rng.uniform(x_start + 10, x_end - 10), rng.uniform(-wr + 1.2, wr - 1.2)])
        _car(b, rng, free, p, rng.uniform(3.8, 4.8))

    elevation, azimuth = np.deg2rad(rng.uniform(20, 65)), rng.uniform(0, 2 * np.pi)
    sun = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    horizon = np.array([0.75, 0.8, 0.85]) * rng.uniform(0.8, 1.1)
    zenith = np.array([0.3, 0.45, 0.8]) * rng.uniform(0.7, 1.1)
    lighting = Lighting(
        ambient=float(rng.uniform(0.35, 0.6)), lamp_pos=np.zeros((0, 3)), lamp_power=np.zeros(0),
        lamp_zone=np.zeros(0, dtype=np.int64), sun_dir=sun,
        sun_power=float(rng.uniform(1.0, 2.2)), sky=np.stack([horizon, zenith]) ** 2.2,
    )
    return b.build(name, "street", lighting, trajectories)


def _car(b: SceneBuilder, rng: np.random.Generator, free: FreeSpace, center: np.ndarray, length: float) -> None:
    """A car: a dark wheel band, the body, and a glazed cabin, roughly along the street."""
    width = rng.uniform(1.6, 1.9)
    yaw = rng.choice([0.0, np.pi]) + np.deg2rad(rng.normal(0, 2.0))
    if not free.try_place(center, np.array([length, width]), yaw):
        return
    body_top = rng.uniform(0.9, 1.1)
    b.oriented_box(center, 0.0, 0.35, np.array([length * 0.85, width * 0.9]), yaw, b.material("tyre"))
    b.oriented_box(center, 0.3, body_top, np.array([length, width]), yaw, b.material("car"))
    shift = rng.uniform(-0.1, 0.1) * length
    cabin = center + shift * np.array([np.cos(yaw), np.sin(yaw)])
    b.oriented_box(cabin, body_top, body_top + rng.uniform(0.4, 0.6), np.array([length * 0.55, width * 0.88]),
                   yaw, b.material("glass"))


SCENE_FAMILIES = {"indoor": indoor_scene, "street": street_scene}
