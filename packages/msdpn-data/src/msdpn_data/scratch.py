"""A small, real, geometrically consistent store written on the spot, where no dataset is needed:
``msdpn-bench profile --speed`` measures its training loader on one, and tests use it
(:mod:`msdpn_data.testing.stores`).

The rig: a pinhole camera (``fx = fy = W``, centred principal point) and a level 2D laser
``laser_height`` metres below it, both facing a fronto-parallel wall. Frame ``k`` sees the wall
at ``wall + 0.25 k`` metres, so the ground truth is that constant depth everywhere and every
beam ``i`` of the scan returns ``d / cos(angle_i)``: projected, the beams land on one image row
with exactly the ground-truth depth.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

from msdpn_data.store import StoreWriter

#: Maps REP-103 laser axes (x forward, y left, z up) to camera axes (x right, y down, z forward).
LASER_TO_CAMERA_ROTATION = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def rig(size: tuple[int, int] = (48, 64), laser_height: float = 0.05) -> tuple[PinholeCamera, RigidTransform]:
    """The test rig: camera of ``size = (H, W)`` and the laser ``laser_height`` m below it."""
    h, w = size
    camera = PinholeCamera(fx=w, fy=w, cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h)
    return camera, RigidTransform(LASER_TO_CAMERA_ROTATION, [0.0, laser_height, 0.0])


def wall_scan(distance: float, beams: int = 181, fov_deg: float = 120.0) -> LaserScan:
    """A level scan of a wall ``distance`` m ahead: beams from ``-fov/2`` to ``+fov/2``."""
    angles = np.deg2rad(np.linspace(-fov_deg / 2, fov_deg / 2, beams))
    ranges = (distance / np.cos(angles)).astype(np.float32)
    return LaserScan(ranges, float(angles[0]), float(angles[1] - angles[0]), 0.05, 30.0)


def frame_content(k: int, size: tuple[int, int], wall: float, beams: int) -> tuple[np.ndarray, np.ndarray, LaserScan]:
    """``rgb (H, W, 3) uint8``, ``depth (H, W) float32 m`` and the scan of frame ``k``."""
    h, w = size
    d = wall + 0.25 * k
    v, u = np.mgrid[0:h, 0:w]
    rgb = np.stack([(4 * u + 16 * k) % 256, (4 * v) % 256, np.full_like(u, (40 * k) % 256)], -1)
    depth = np.full((h, w), np.float32(round(d, 3)), np.float32)
    return rgb.astype(np.uint8), depth, wall_scan(d, beams)


def make_store(
    path: str | Path,
    *,
    frames: int = 6,
    size: tuple[int, int] = (48, 64),
    sequences: int = 1,
    splits: Sequence[str] = ("train", "test"),
    beams: int = 181,
    wall: float = 3.0,
    laser_height: float = 0.05,
    backend: str | None = None,
    dataset: str = "synthetic",
    depth_units: str = "m",
    depth_range: tuple[float, float] = (0.1, 20.0),
    min_valid_beams: int = 0,
) -> Path:
    """Write a complete store of ``frames`` frames per sequence and return its path.

    Sequences are ``seq-0``, ``seq-1``, ...; frame ``k`` has key ``"{k:06d}"``, split
    ``splits[k % len(splits)]`` and timestamp ``0.1 k`` s.
    """
    path = Path(path)
    camera, laser_to_camera = rig(size, laser_height)
    with StoreWriter.open(
        path, dataset=dataset, depth_units=depth_units, depth_range=depth_range,
        command=f"make_store({str(path)!r})", options={"frames": frames, "size": list(size)},
        backend=backend, min_valid_beams=min_valid_beams,
    ) as writer:
        for s in range(sequences):
            name = f"seq-{s}"
            writer.add_sequence(name, camera=camera, laser_to_camera=laser_to_camera,
                                provenance={"tool": "msdpn_data.scratch", "sources": []})
            for k in range(frames):
                rgb, depth, scan = frame_content(k, size, wall, beams)
                writer.add_frame(name, key=f"{k:06d}", rgb=rgb, depth=depth, scan=scan,
                                 timestamp=0.1 * k, split=splits[k % len(splits)])
    return path
