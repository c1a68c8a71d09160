"""``msdpn-data overlay STORE --frame N``: the 2D scan drawn on the image (the paper's Fig. 2b).

Each valid beam is projected with the stored intrinsics and laser-to-camera transform (Eq. 1-2,
z-buffered as for ``proj-d``) and drawn as a dot coloured by its depth (near red, far blue: the
jet colour map, reversed). If the extrinsics are right the dots lie on the surfaces the laser
hits; a shifted or tilted line shows at once that they are not.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import click
import cv2
import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.projection import project_scan
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

from msdpn_data.store import open_store
from msdpn_data.store.errors import StoreError


@dataclass(frozen=True)
class Overlay:
    """The picture and what landed in it.

    Attributes:
        image: ``(H, W, 3)`` uint8 BGR (what ``cv2.imwrite`` takes).
        u, v: ``(M,)`` int64 pixel column and row of each drawn beam.
        depth: ``(M,)`` float32 metres.
        beams: number of valid beams of the scan.
    """

    image: np.ndarray
    u: np.ndarray
    v: np.ndarray
    depth: np.ndarray
    beams: int


def depth_colors(depth: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``(M,)`` metres -> ``(M, 3)`` uint8 BGR: ``lo`` red through ``hi`` blue (jet, reversed)."""
    span = max(hi - lo, 1e-6)
    level = np.clip((hi - np.asarray(depth, np.float64)) / span, 0.0, 1.0)
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_JET)[:, 0]
    return lut[np.rint(level * 255).astype(np.int64)]


def render_overlay(rgb: np.ndarray, scan: LaserScan, camera: PinholeCamera,
                   laser_to_camera: RigidTransform, *, radius: int | None = None) -> Overlay:
    """Draw ``scan`` on ``rgb`` (``(H, W, 3)`` uint8 RGB).

    Args:
        radius: dot radius in pixels (1 = single pixels); default ``max(1, W // 320)``.
    """
    hits = project_scan(scan, camera, laser_to_camera)
    img = np.ascontiguousarray(rgb[:, :, ::-1])
    r = max(1, camera.width // 320) if radius is None else radius
    if len(hits):
        colors = depth_colors(hits.depth, float(hits.depth.min()), float(hits.depth.max()))
        # Dots without a loop: write each hit's number + 1 at its pixel, grow it by a disc
        # (a max filter, so overlapping dots keep one hit's colour), then look the colours up.
        label = np.zeros(camera.size, dtype=np.float32)  # float32: exact up to 2**24 hits
        label[hits.v, hits.u] = np.arange(1, len(hits) + 1, dtype=np.float32)
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r - 1, 2 * r - 1))
        label = cv2.dilate(label, disc).astype(np.int64)
        dot = label > 0
        img[dot] = colors[label[dot] - 1]
    return Overlay(img, hits.u, hits.v, hits.depth, int(scan.valid.sum()))


@click.command("overlay")
@click.argument("store", type=click.Path(path_type=Path))
@click.option("--frame", "index", type=int, required=True, help="Frame index in the store (0-based).")
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="PNG to write; default STORE-NAME_frame-N.png in the current folder.")
@click.option("--radius", type=click.IntRange(min=1), default=None, help="Dot radius in pixels.")
def overlay_command(store: Path, index: int, out: Path | None, radius: int | None) -> None:
    """Write a picture of frame N's scan projected onto its image, coloured by depth."""
    s = open_store(store)
    if not -len(s) <= index < len(s):
        raise StoreError(f"{store}: frame {index} does not exist; the store has {len(s)} frames")
    f = s[index]
    ov = render_overlay(f.rgb, f.scan, f.camera, f.laser_to_camera, radius=radius)
    out = out or Path(f"{Path(store).stem}_frame-{index % len(s)}.png")
    if out.suffix.lower() != ".png":
        raise click.BadParameter(f"{out}: the overlay is written as PNG; use a .png name", param_hint="--out")
    if not cv2.imwrite(str(out), ov.image):
        raise StoreError(f"{out}: cannot write the picture")
    text = f"{out}: frame {f.index} ({f.sequence}/{f.key}), {len(ov.u)} of {ov.beams} valid beams in the image"
    if len(ov.u):
        text += (f", rows {int(ov.v.min())}-{int(ov.v.max())} of {f.camera.height}, "
                 f"depth {float(ov.depth.min()):.2f}-{float(ov.depth.max()):.2f} m (red near, blue far)")
    click.echo(text)
