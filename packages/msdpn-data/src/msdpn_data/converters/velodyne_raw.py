"""A projected multi-line LiDAR image (KITTI depth completion's ``velodyne_raw``): the true ring of
each of its pixels, from the raw scan, and a 2D slice cut from it by pitch where there is no raw scan.

The benchmark's ``velodyne_raw`` PNGs carry no ring. Where the raw drive's ``velodyne_points``
scan is present, its rings are exact (:func:`~msdpn_data.converters.velodyne.find_rings`), and
:func:`ring_image` projects them into the camera and gives each ``velodyne_raw`` pixel the ring of
the projected point that lands on it (or next to it) at the same depth. Where only the PNG exists,
:func:`pitch_slice` bins the back-projected pixels by pitch as the peers' ``pitch-bins`` recipe does
(:mod:`msdpn_core.lines`) and resamples the bin that holds the slice plane as a 2D scan.
"""

from __future__ import annotations

import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.lines import NO_RING, PEER_BINS, lidar_pitch, pitch_labels
from msdpn_core.projection import project_points
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

from msdpn_data.converters.velodyne import SliceConfig, resample_scan

#: A ``velodyne_raw`` pixel takes the ring of a projected raw point within one pixel of it whose
#: depth differs by at most this share of its depth plus the PNG's step (1/256 m).
RING_MATCH_REL = 0.01
RING_MATCH_ABS = 1.0 / 256.0


def projected_rings(points: np.ndarray, ring: np.ndarray, camera: PinholeCamera,
                    velo_to_camera: RigidTransform) -> tuple[np.ndarray, np.ndarray]:
    """The raw scan projected into the image, z-buffered: ``(H, W)`` float32 depth (metres, 0 =
    none) and ``(H, W)`` uint8 ring of the point kept at each pixel (``NO_RING``: none).

    ``points`` ``(N, >=3)`` metres in the Velodyne frame, ``ring`` ``(N,)`` their rings.
    """
    hits = project_points(velo_to_camera.apply(points[:, :3]), camera)
    depth = np.zeros(camera.size, np.float32)
    rings = np.full(camera.size, NO_RING, np.uint8)
    depth[hits.v, hits.u] = hits.depth
    rings[hits.v, hits.u] = ring[hits.index]
    return depth, rings


def ring_image(lidar: np.ndarray, raw_depth: np.ndarray, raw_ring: np.ndarray) -> np.ndarray:
    """Each pixel's ring: that of the projected raw point (:func:`projected_rings`) on the same
    pixel or one of its 8 neighbours whose depth is nearest the pixel's, if within
    ``RING_MATCH_REL * depth + RING_MATCH_ABS``; ``NO_RING`` elsewhere.

    Args:
        lidar: ``(H, W)`` metres, the ``velodyne_raw`` depth (0 = no point).
        raw_depth: ``(H, W)`` metres, the raw scan's projection (:func:`projected_rings`).
        raw_ring: ``(H, W)`` uint8, its rings.

    Returns:
        ``(H, W)`` uint8.
    """
    h, w = lidar.shape
    depth = np.pad(raw_depth, 1)
    ring = np.pad(raw_ring, 1, constant_values=NO_RING)
    best = np.full((h, w), np.inf)
    out = np.full((h, w), NO_RING, np.uint8)
    for dv, du in ((0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)):
        z = depth[1 + dv: 1 + dv + h, 1 + du: 1 + du + w]
        err = np.where(z > 0, np.abs(z - lidar.astype(np.float64)), np.inf)
        better = err < best  # strictly: the pixel itself wins a tie
        best[better] = err[better]
        out[better] = ring[1 + dv: 1 + dv + h, 1 + du: 1 + du + w][better]
    out[~((lidar > 0) & (best <= RING_MATCH_REL * lidar + RING_MATCH_ABS))] = NO_RING
    return out


def pitch_slice(lidar: np.ndarray, camera: PinholeCamera, lidar_to_camera: RigidTransform,
                config: SliceConfig) -> LaserScan:
    """A 2D scan from a LiDAR depth image alone: its pixels back-projected into the LiDAR frame,
    binned by pitch as ``pitch-bins`` bins them (64 equal bins of the frame's pitch range, label
    ``ceil``), the bin that holds ``config.elevation_deg`` (the nearest end bin if outside)
    resampled like a 2D laser in the LiDAR's x-y plane (:func:`resample_scan`).

    ``lidar`` ``(H, W)`` metres, 0 = no point. A frame without a pixel gives a scan without a
    valid beam (the conversion skips it).
    """
    _, _, points, pitch = lidar_pitch(lidar, camera, lidar_to_camera)
    if pitch.size == 0:
        return resample_scan(np.zeros((0, 3)), config)
    labels = pitch_labels(pitch, PEER_BINS, "ceil")
    low, interval = np.min(pitch), (np.max(pitch) - np.min(pitch)) / float(PEER_BINS)
    target = 0.0 if interval == 0 else np.ceil((np.radians(config.elevation_deg) - low) / interval)
    return resample_scan(points[labels == np.clip(target, 0, PEER_BINS)], config)
