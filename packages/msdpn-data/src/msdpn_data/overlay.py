"""The 2D scan drawn on the image (the paper's Fig. 2b), for ``msdpn-data overlay``.

Each valid beam is projected with the stored intrinsics and laser-to-camera transform (Eq. 1-2,
z-buffered as for ``proj-d``) and drawn as a dot coloured by its depth over the frame's own range
(turbo by default: near = dark blue, far = dark red; the paper's jet on request: :mod:`msdpn_data.colour`).
If the extrinsics are right the dots lie on the surfaces the laser hits; a shifted or tilted
line shows at once that they are not.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.projection import project_scan
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

from msdpn_data.colour import DEPTH_MAP, colourise_depth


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


def render_overlay(rgb: np.ndarray, scan: LaserScan, camera: PinholeCamera,
                   laser_to_camera: RigidTransform, *, radius: int | None = None,
                   colour_map: str = DEPTH_MAP) -> Overlay:
    """Draw ``scan`` on ``rgb`` (``(H, W, 3)`` uint8 RGB).

    Args:
        radius: dot radius in pixels (1 = single pixels); default ``max(1, W // 320)``.
        colour_map: the dots' colours (``msdpn_data.colour.COLOUR_MAPS``), nearest to farthest.
    """
    hits = project_scan(scan, camera, laser_to_camera)
    img = np.ascontiguousarray(rgb[:, :, ::-1])
    r = max(1, camera.width // 320) if radius is None else radius
    if len(hits):
        colors = colourise_depth(hits.depth, float(hits.depth.min()), float(hits.depth.max()), colour_map)[:, ::-1]  # BGR
        # Dots without a loop: write each hit's number + 1 at its pixel, grow it by a disc
        # (a max filter, so overlapping dots keep one hit's colour), then look the colours up.
        label = np.zeros(camera.size, dtype=np.float32)  # float32: exact up to 2**24 hits
        label[hits.v, hits.u] = np.arange(1, len(hits) + 1, dtype=np.float32)
        disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r - 1, 2 * r - 1))
        label = cv2.dilate(label, disc).astype(np.int64)
        dot = label > 0
        img[dot] = colors[label[dot] - 1]
    return Overlay(img, hits.u, hits.v, hits.depth, int(scan.valid.sum()))
