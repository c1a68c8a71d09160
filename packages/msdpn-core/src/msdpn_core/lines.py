"""N lines of a multi-line LiDAR: which pixels of its projected depth image each recipe keeps.

Depth-completion methods report KITTI results for 1 to 64 lines of the HDL-64E, and do not agree
on which rings "N lines" are. Each recipe here is one of theirs, step for step
(docs/datasets/kitti.md, "N lines"); every one keeps all pixels at N = 64, as their loaders do:

- ``rings``: the true ring (laser) of each pixel, from the raw scan's storage order; the lasers
  ``floor((k + 1/2) * L / N)``, ``k = 0 .. N-1``, of the sensor's ``L``, evenly spaced.
- ``ognidc`` (OGNI-DC, ECCV 2024, ``src/data/kittidc.py``): back-project with ``K`` into the
  camera frame, pitch ``arcsin(y / |p|)``, label ``round((pitch - min) / ((max - min) / 64))``,
  keep ``label % (64 / N) == 0``.
- ``depthprompting`` (DepthPrompting, CVPR 2024, ``data/lidar.py``): as OGNI-DC with
  ``(max - min) / 65`` and the label raised by ``(64 / N) / 2`` before the same test.
- ``pitch-bins`` (the non-learning script SpAgNet points to, ``subsample_Lidar_val.py``):
  back-project the pixels deeper than 0.1 m, move them into the LiDAR frame, pitch
  ``arcsin(z / |p|)``, label ``ceil((pitch - min) / ((max - min) / 64))``, keep
  ``label % (64 / N) == 0``.

Pitch is measured over the pixels of the image at hand (min and max of that frame), as the peers
do, so the three pitch recipes depend on the frame and on the crop; ``rings`` does not.
"""

from __future__ import annotations

import numpy as np

from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import MsdpnError
from msdpn_core.transform import RigidTransform

#: The recipes, by the names ``--line-protocol`` takes.
LINE_PROTOCOLS = ("rings", "ognidc", "depthprompting", "pitch-bins")
#: A pixel's ring label where its ring is unknown (or it has no LiDAR point).
NO_RING = 255
#: The peers' recipes bin pitch for the HDL-64E's 64 lasers whatever the sensor.
PEER_BINS = 64
#: ``pitch-bins`` drops the pixels at or nearer than this (metres), as its script does.
PITCH_BINS_MIN_DEPTH = 0.1


class LineProtocolError(MsdpnError, ValueError):
    """A line count or recipe that cannot be applied (to this frame)."""


def ring_choice(lines: int, lasers: int) -> np.ndarray:
    """The ``lines`` ring ids of ``lasers`` that the ``rings`` recipe keeps, ascending (int64)."""
    if not 1 <= lines <= lasers:
        raise LineProtocolError(f"--lines {lines}: a {lasers}-line LiDAR keeps 1 to {lasers} lines")
    return np.floor((np.arange(lines) + 0.5) * lasers / lines).astype(np.int64)


def back_project(depth: np.ndarray, camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixels with depth, as the peers back-project them: ``K^-1 [u, v, 1]^T * z``.

    Args:
        depth: ``(H, W)`` metres, 0 = no point.
        camera: its intrinsics.

    Returns:
        rows ``v`` and columns ``u`` ``(M,)`` int64, and ``(M, 3)`` float64 camera-frame points.
    """
    v, u = np.nonzero(depth > 0)
    z = depth[v, u].astype(np.float64)
    points = np.linalg.inv(camera.K) @ (np.vstack([u, v, np.ones_like(u)]) * z)
    return v, u, points.T


def pitch_labels(pitch: np.ndarray, bins: int, rounding: str) -> np.ndarray:
    """Bin labels of ``(M,)`` pitch angles (radians): ``bins`` equal bins from their min to max,
    label ``round`` or ``ceil`` of ``(pitch - min) / ((max - min) / bins)`` (the peers' formula,
    in their order of operations, so that labels on a bin edge fall as theirs do)."""
    if pitch.size == 0:
        return np.zeros(0, np.float64)
    low = np.min(pitch)
    interval = (np.max(pitch) - low) / float(bins)
    if interval == 0:  # one pitch only: every point in bin 0
        return np.zeros(pitch.size, np.float64)
    scaled = (pitch - low) / interval
    return np.round(scaled) if rounding == "round" else np.ceil(scaled)


def lidar_pitch(depth: np.ndarray, camera: PinholeCamera, lidar_to_camera: RigidTransform
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``pitch-bins``' points: the pixels deeper than 0.1 m, back-projected and moved into the
    LiDAR frame (z up). Returns their rows and columns ``(M,)``, the ``(M, 3)`` points (metres,
    LiDAR frame) and their pitch ``arcsin(z / |p|)`` ``(M,)`` (radians)."""
    v, u, cam = back_project(np.where(depth > PITCH_BINS_MIN_DEPTH, depth, 0), camera)
    lidar = lidar_to_camera.inverse().apply(cam)
    return v, u, lidar, np.arcsin(lidar[:, 2] / np.linalg.norm(lidar, axis=1))


def check_line_protocol(lines: int, protocol: str, *, rings: bool = True, extrinsics: bool = True,
                        lasers: int = PEER_BINS) -> None:
    """Refuse what :func:`keep_lines` would refuse on every frame of a sensor, before any is read.

    Args:
        lines: N, the lines to keep.
        protocol: one of :data:`LINE_PROTOCOLS`.
        rings: whether each pixel's true ring is known (``rings`` needs it).
        extrinsics: whether the LiDAR's extrinsics are known (``pitch-bins`` needs them).
        lasers: the sensor's laser count (``rings`` keeps 1 to that many).

    Raises:
        LineProtocolError: an unknown recipe, a line count it cannot take, or a missing input.
    """
    if protocol == "rings":
        if not rings:
            raise LineProtocolError("--line-protocol rings needs each pixel's true ring, which this frame "
                                    "lacks (no raw scan); use ognidc, depthprompting or pitch-bins")
        ring_choice(lines, lasers)
        return
    if protocol not in LINE_PROTOCOLS:
        raise LineProtocolError(f"unknown line protocol {protocol!r}; use one of {', '.join(LINE_PROTOCOLS)}")
    if lines < 1 or PEER_BINS % lines:
        raise LineProtocolError(f"--lines {lines}: the {protocol} recipe keeps every (64/N)-th pitch bin, "
                                f"so N must divide 64")
    if protocol == "pitch-bins" and not extrinsics:
        raise LineProtocolError("--line-protocol pitch-bins needs the LiDAR's extrinsics, which this "
                                "frame lacks; use ognidc or depthprompting")


def keep_lines(depth: np.ndarray, lines: int, protocol: str = "rings", *, ring: np.ndarray | None = None,
               camera: PinholeCamera | None = None, lidar_to_camera: RigidTransform | None = None,
               lasers: int = PEER_BINS) -> np.ndarray:
    """The pixels of a projected LiDAR depth image that ``lines`` of its lines keep.

    Args:
        depth: ``(H, W)`` metres, 0 = no point.
        lines: N, the lines to keep.
        protocol: one of :data:`LINE_PROTOCOLS`.
        ring: ``(H, W)`` uint8 ring ids, :data:`NO_RING` where unknown (``rings`` needs it).
        camera: the image's intrinsics (the pitch recipes need them).
        lidar_to_camera: maps LiDAR points into the camera frame (``pitch-bins`` needs it).
        lasers: the sensor's laser count (``rings`` spaces its choice over them).

    Returns:
        ``(H, W)`` bool: the kept pixels (a subset of ``depth > 0``).

    Raises:
        LineProtocolError: an unknown recipe, a line count it cannot take, or a missing input.
    """
    check_line_protocol(lines, protocol, rings=ring is not None, extrinsics=lidar_to_camera is not None,
                        lasers=lasers)
    has = depth > 0
    if protocol == "rings":
        return has & np.isin(ring, ring_choice(lines, lasers))
    if lines == PEER_BINS:
        return has
    if camera is None:
        raise LineProtocolError(f"--line-protocol {protocol} needs the image's intrinsics")
    step = PEER_BINS // lines
    if protocol == "pitch-bins":
        v, u, _, pitch = lidar_pitch(depth, camera, lidar_to_camera)
        keep = pitch_labels(pitch, PEER_BINS, "ceil") % step == 0
    else:
        v, u, cam = back_project(depth, camera)
        pitch = np.arcsin(cam[:, 1] / np.linalg.norm(cam, axis=1))
        if protocol == "ognidc":
            keep = pitch_labels(pitch, PEER_BINS, "round") % step == 0
        else:  # depthprompting: 65 bins, and the label shifted by half a step
            keep = (pitch_labels(pitch, PEER_BINS + 1, "round") + step / 2.0) % step == 0
    out = np.zeros(depth.shape, bool)
    out[v[keep], u[keep]] = True
    return out
