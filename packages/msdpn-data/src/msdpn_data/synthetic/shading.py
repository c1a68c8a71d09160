"""Procedural materials, lighting and image formation for the synthetic scenes.

Every surface gets its own random colours and one of a few procedural patterns (plaster noise,
tiles, planks, bricks, facade windows, asphalt with a lane line), evaluated in the surface's own
metric coordinates, so the image carries edges and texture. Brightness comes from Lambertian
point lights (indoor: one or more per room, lighting only their room, with inverse-square
falloff from the lamp, not from the camera) or a sun and a sky (street), plus ambient light, then
a per-frame auto-exposure, gamma, a slight lens blur and sensor noise. Colours are drawn per
surface, independently of where the surface is, so colour does not encode depth.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import cv2
import numpy as np

from msdpn_data.synthetic.raycast import Surface


class Pattern(IntEnum):
    """The procedural patterns; a material's ``scale`` is the pattern's period in metres."""

    PLAIN = 0
    NOISE = 1
    TILES = 2
    PLANKS = 3
    BRICKS = 4
    WINDOWS = 5
    ROAD = 6


@dataclass(frozen=True, eq=False)
class Materials:
    """Per-material parameters, indexed by material id.

    Attributes:
        color_a: ``(M, 3)`` float32 linear RGB in [0, 1], the main colour.
        color_b: ``(M, 3)`` float32, the second colour (grout, mortar, glass, lane paint, grain).
        pattern: ``(M,)`` int :class:`Pattern`.
        scale: ``(M,)`` float32 pattern period, metres.
        param: ``(M,)`` float32 pattern-specific number (ROAD: the ``v`` coordinate of the lane
            line; WINDOWS: storey height over window spacing).
        seed: ``(M,)`` uint32 noise seed.
    """

    color_a: np.ndarray
    color_b: np.ndarray
    pattern: np.ndarray
    scale: np.ndarray
    param: np.ndarray
    seed: np.ndarray


@dataclass(frozen=True, eq=False)
class Lighting:
    """Lights of a scene.

    Attributes:
        ambient: ambient irradiance (unitless).
        lamp_pos: ``(L, 3)`` point-light positions, metres.
        lamp_power: ``(L,)`` point-light power (irradiance at 1 m, facing).
        lamp_zone: ``(L,)`` int zone each lamp lights (see ``Geometry.zone``); lamps cast no
            shadows, and lighting only their own room stands in for the walls' shadows.
        sun_dir: ``(3,)`` unit vector towards the sun, or zeros for none.
        sun_power: irradiance of the sun on a facing surface.
        sky: ``(2, 3)`` linear RGB at the horizon and the zenith, used where a ray hits nothing.
    """

    ambient: float
    lamp_pos: np.ndarray
    lamp_power: np.ndarray
    lamp_zone: np.ndarray
    sun_dir: np.ndarray
    sun_power: float
    sky: np.ndarray


def _hash01(ix: np.ndarray, iy: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """A float32 in [0, 1) per integer lattice point (an integer hash, no state)."""
    h = (ix.astype(np.int32).view(np.uint32) * np.uint32(0x8DA6B343)) ^ (
        iy.astype(np.int32).view(np.uint32) * np.uint32(0xD8163841)) ^ (seed * np.uint32(0xCB1AB31F))
    h ^= h >> np.uint32(13)
    h *= np.uint32(0x5BD1E995)
    h ^= h >> np.uint32(15)
    return (h >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / (1 << 24))


def value_noise(x: np.ndarray, y: np.ndarray, seed: np.ndarray, octaves: int = 2) -> np.ndarray:
    """Smooth lattice noise in [0, 1], summed over octaves (each half the period and weight).

    ``x``, ``y``: float32 coordinates in lattice cells; ``seed``: uint32, same shape.
    """
    total = np.zeros(np.shape(x), dtype=np.float32)
    weight = 0.0
    for o in range(octaves):
        f = np.float32(2**o)
        xs, ys = x * f, y * f
        ix, iy = np.floor(xs), np.floor(ys)
        fx, fy = (xs - ix).astype(np.float32), (ys - iy).astype(np.float32)
        fx, fy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
        s = seed + np.uint32(o * 101)
        n00, n10 = _hash01(ix, iy, s), _hash01(ix + 1, iy, s)
        n01, n11 = _hash01(ix, iy + 1, s), _hash01(ix + 1, iy + 1, s)
        top, bottom = n00 + (n10 - n00) * fx, n01 + (n11 - n01) * fx
        total += (top + (bottom - top) * fy) / f
        weight += 1 / float(f)
    return total / np.float32(weight)


def _lines(coord: np.ndarray, width: float) -> np.ndarray:
    """1 within ``width`` (in periods) of an integer coordinate, else 0."""
    frac = coord - np.floor(coord)
    return ((frac < width / 2) | (frac > 1 - width / 2)).astype(np.float32)


def _pattern(kind: int, u: np.ndarray, v: np.ndarray, scale: np.ndarray, param: np.ndarray,
             seed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mix weight towards ``color_b`` and a brightness factor, both ``(N,)`` float32."""
    x, y = u / scale, v / scale
    grain = value_noise(x * 4, y * 4, seed, octaves=1)
    if kind == Pattern.PLAIN:
        return np.zeros_like(grain), 0.94 + 0.12 * grain
    if kind == Pattern.NOISE:
        return value_noise(x, y, seed + np.uint32(7)), 0.9 + 0.2 * grain
    if kind == Pattern.TILES:
        cell = _hash01(np.floor(x), np.floor(y), seed)
        return np.maximum(_lines(x, 0.06), _lines(y, 0.06)), 0.85 + 0.3 * cell
    if kind == Pattern.PLANKS:
        row = np.floor(y)
        along = x * 0.25 + _hash01(row, row, seed)
        plank = _hash01(np.floor(along), row, seed)
        streaks = value_noise(x * 0.5, y * 12, seed)
        return np.maximum(_lines(y, 0.04), _lines(along, 0.01)), 0.75 + 0.3 * plank + 0.15 * streaks
    if kind == Pattern.BRICKS:
        row = np.floor(y * 2.5)
        bx = x + 0.5 * (row % 2)
        mortar = np.maximum(_lines(y * 2.5, 0.12), _lines(bx, 0.05))
        return mortar, 0.8 + 0.35 * _hash01(np.floor(bx), row, seed)
    if kind == Pattern.WINDOWS:
        fx, fy = x - np.floor(x), (v / (scale * param)) - np.floor(v / (scale * param))
        glass = ((fx > 0.22) & (fx < 0.78) & (fy > 0.3) & (fy < 0.85)).astype(np.float32)
        return glass, 0.85 + 0.3 * grain
    if kind == Pattern.ROAD:
        dashed = (np.abs(v - param) < 0.07) & ((u / 6.0 - np.floor(u / 6.0)) < 0.5)
        return dashed.astype(np.float32), 0.8 + 0.4 * grain
    raise ValueError(f"unknown pattern {kind}")


def albedo(materials: Materials, material: np.ndarray, surface: Surface) -> np.ndarray:
    """Textured surface colour at each hit.

    Args:
        material: ``(N,)`` material id per hit.
        surface: the hits' surface coordinates and face ids.

    Returns:
        ``(N, 3)`` float32 linear RGB in [0, 1].
    """
    out = np.empty((material.size, 3), dtype=np.float32)
    kinds = materials.pattern[material]
    for kind in np.flatnonzero(np.bincount(kinds, minlength=len(Pattern))):
        sel = np.flatnonzero(kinds == kind)
        m = material[sel]
        # Each face of a box gets its own noise phase, so faces do not repeat each other.
        seed = materials.seed[m] + surface.face[sel].astype(np.uint32) * np.uint32(7919)
        mix, bright = _pattern(int(kind), surface.uv[sel, 0], surface.uv[sel, 1],
                               materials.scale[m], materials.param[m], seed)
        a, b = materials.color_a[m], materials.color_b[m]
        out[sel] = (a + (b - a) * mix[:, None]) * np.clip(bright, 0, 1.5)[:, None]
    return np.clip(out, 0, 1)


def irradiance(lighting: Lighting, surface: Surface, zone: np.ndarray) -> np.ndarray:
    """Light arriving at each hit: ambient, sun, and the lamps of the hit's zone.

    Args:
        surface: the hits.
        zone: ``(N,)`` zone of the primitive hit.

    Returns:
        ``(N,)`` float32 irradiance.
    """
    p, n = surface.point, surface.normal
    light = np.float32(lighting.ambient) * (0.8 + 0.2 * np.abs(n[:, 2]))
    if lighting.sun_power > 0:
        light += np.float32(lighting.sun_power) * np.clip(n @ lighting.sun_dir.astype(np.float32), 0, None)
    for z in np.unique(lighting.lamp_zone):
        sel = np.flatnonzero(zone == z)
        ps, ns = p[sel], n[sel]
        mine = lighting.lamp_zone == z
        for pos, power in zip(lighting.lamp_pos[mine], lighting.lamp_power[mine], strict=True):
            to_lamp = pos.astype(np.float32) - ps
            d2 = np.einsum("ij,ij->i", to_lamp, to_lamp)
            cos = np.clip(np.einsum("ij,ij->i", ns, to_lamp), 0, None) / np.sqrt(d2)
            # The +0.25 m^2 keeps the lamp's neighbourhood finite (a lamp has a size).
            light[sel] += np.float32(power) * cos / (d2 + np.float32(0.25))
    return light


def sky_color(lighting: Lighting, dirs: np.ndarray) -> np.ndarray:
    """Sky radiance for rays that hit nothing: ``dirs`` ``(N, 3)`` -> ``(N, 3)`` float32."""
    elevation = np.clip(dirs[:, 2] / np.linalg.norm(dirs, axis=1), 0, 1)[:, None] ** 0.6
    return (lighting.sky[0] * (1 - elevation) + lighting.sky[1] * elevation).astype(np.float32)


def expose(radiance: np.ndarray, rng: np.random.Generator, *, gain: float = 1.0,
           noise_std: float = 1.5) -> np.ndarray:
    """Camera response: auto-exposure, slight blur, gamma, sensor noise, 8-bit quantisation.

    Args:
        radiance: ``(H, W, 3)`` float32 linear radiance.
        rng: the frame's noise generator.
        gain: the sequence's exposure bias (1 = auto-exposure to a mid-grey mean).
        noise_std: sensor noise, in 8-bit levels.

    Returns:
        ``(H, W, 3)`` uint8 RGB.
    """
    level = float(np.mean(radiance)) + 1e-6
    img = radiance * (gain * 0.2 / level)
    img = cv2.GaussianBlur(img, (3, 3), 0.6)
    img = 255.0 * np.clip(img, 0, 1) ** (1 / 2.2)
    img += rng.standard_normal(img.shape, dtype=np.float32) * np.float32(noise_std)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
