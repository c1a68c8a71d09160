"""Smooth rig trajectories: a uniform cubic B-spline through random control points, walked at a
constant speed, with the view direction swinging slowly about the direction of travel.

A uniform cubic B-spline stays inside the convex hull of its control points, so drawing them in
a free rectangle keeps the whole path in it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Rig poses of one sequence, one per frame.

    Attributes:
        xy: ``(N, 2)`` laser positions in the world, metres.
        yaw: ``(N,)`` heading of the laser's +x axis about world +z, radians.
    """

    xy: np.ndarray
    yaw: np.ndarray

    def __len__(self) -> int:
        return int(self.yaw.size)


def _bspline(control: np.ndarray, samples_per_span: int = 64) -> np.ndarray:
    """Dense points ``(S, 2)`` on the uniform cubic B-spline of ``control`` ``(P, 2)``, P >= 4."""
    t = np.linspace(0.0, 1.0, samples_per_span, endpoint=False)
    basis = np.stack([(1 - t) ** 3, 3 * t**3 - 6 * t**2 + 4, -3 * t**3 + 3 * t**2 + 3 * t + 1, t**3], 1) / 6
    spans = np.stack([control[i : i + 4] for i in range(control.shape[0] - 3)])  # (P-3, 4, 2)
    return np.einsum("sk,pkd->psd", basis, spans).reshape(-1, 2)


def walk(control: np.ndarray, n_frames: int, step: float, rng: np.random.Generator, *,
         pan_deg: tuple[float, float] = (0.0, 35.0)) -> Trajectory:
    """Walk the spline through ``control`` at ``step`` metres per frame.

    Args:
        control: ``(P, 2)`` control points, metres (P >= 4).
        n_frames: number of poses.
        step: distance between frames, metres; shortened if the path is too short.
        rng: draws the view's swing (amplitude in ``pan_deg``, period and phase).

    Returns:
        The trajectory; ``yaw`` follows the path's direction plus a slow sinusoidal swing.
    """
    dense = _bspline(np.asarray(control, dtype=np.float64))
    seg = np.linalg.norm(np.diff(dense, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    step = min(step, arc[-1] / max(n_frames - 1, 1))
    s = np.arange(n_frames) * step
    xy = np.stack([np.interp(s, arc, dense[:, 0]), np.interp(s, arc, dense[:, 1])], 1)
    tangent = np.gradient(dense, axis=0)
    heading = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    amplitude = np.deg2rad(rng.uniform(*pan_deg))
    period = rng.uniform(12, 40)  # frames
    phase = rng.uniform(0, 2 * np.pi)
    yaw = np.interp(s, arc, heading) + amplitude * np.sin(2 * np.pi * np.arange(n_frames) / period + phase)
    return Trajectory(xy, yaw)


def points_in_rect(rng: np.random.Generator, n: int, rect: tuple[float, float, float, float]) -> np.ndarray:
    """``(n, 2)`` uniform points in ``rect = (x0, x1, y0, y1)``."""
    x0, x1, y0, y1 = rect
    return np.stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)], 1)
