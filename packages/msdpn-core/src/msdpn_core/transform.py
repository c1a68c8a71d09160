"""Rigid transforms in SE(3), with the constructors users meet in calibration files.

Naming: a transform ``T_b_a`` maps points from frame ``a`` into frame ``b`` (``p_b = R p_a + t``,
the paper's Eq. 1). ``T_c_b @ T_b_a`` is ``T_c_a``: apply the right-hand one first.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from msdpn_core.errors import GeometryError

_ORTHO_TOL = 1e-6


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``R = Rz(yaw) · Ry(pitch) · Rx(roll)``, angles in radians. Returns ``(3, 3)``."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def rotation_from_quaternion(q: Sequence[float], *, tol: float = 1e-3) -> np.ndarray:
    """Rotation of a unit quaternion ``[x, y, z, w]`` (ROS / Eigen coefficient order).

    The norm must be within ``tol`` of 1 (hand-typed values carry few digits); the quaternion
    is then normalised. Returns ``(3, 3)``.
    """
    v = np.asarray(q, dtype=np.float64).reshape(-1)
    if v.size != 4 or not np.all(np.isfinite(v)):
        raise GeometryError(f"a quaternion needs 4 finite numbers [x, y, z, w], got {v.tolist()}")
    n = float(np.linalg.norm(v))
    if abs(n - 1.0) > tol:
        raise GeometryError(f"quaternion [x, y, z, w] must have unit norm, got norm {n:.6f}")
    x, y, z, w = v / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True, eq=False)
class RigidTransform:
    """A rotation ``R`` (3x3, orthonormal, det +1) and a translation ``t`` (3,), metres."""

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self) -> None:
        r = np.array(self.rotation, dtype=np.float64)
        t = np.array(self.translation, dtype=np.float64).reshape(-1)
        if r.shape != (3, 3) or t.shape != (3,):
            raise GeometryError(f"rotation must be 3x3 and translation 3, got {r.shape}, {t.shape}")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(t))):
            raise GeometryError("rigid transform has non-finite entries")
        err = np.abs(r @ r.T - np.eye(3)).max()
        if err > _ORTHO_TOL:
            raise GeometryError(f"rotation is not orthonormal (|R R^T - I| = {err:.2e})")
        det = np.linalg.det(r)
        if det < 0:
            raise GeometryError(f"rotation has det {det:+.6f}: a reflection, not a rotation")
        r.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation", t)

    @classmethod
    def identity(cls) -> RigidTransform:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_matrix(cls, matrix: np.ndarray) -> RigidTransform:
        """From a 4x4 homogeneous matrix (last row ``0 0 0 1``) or a 3x4 ``[R | t]``."""
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape == (4, 4):
            if np.abs(m[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-9:
                raise GeometryError(
                    f"last row of a 4x4 rigid transform must be 0 0 0 1, got {m[3]}"
                )
            m = m[:3]
        if m.shape != (3, 4):
            raise GeometryError(f"rigid transform must be 4x4 or 3x4, got shape {m.shape}")
        return cls(m[:, :3], m[:, 3])

    @classmethod
    def from_kitti_row(cls, values: Sequence[float]) -> RigidTransform:
        """From KITTI's 12 numbers: a 3x4 ``[R | t]`` in row-major order."""
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        if v.size != 12:
            raise GeometryError(f"a KITTI 3x4 row needs 12 numbers, got {v.size}")
        return cls.from_matrix(v.reshape(3, 4))

    @classmethod
    def from_ssc(cls, ssc: Sequence[float]) -> RigidTransform:
        """From NCLT's "ssc" pose ``[x, y, z, roll, pitch, yaw]``: metres and degrees.

        ``R = Rz(yaw) · Ry(pitch) · Rx(roll)``.
        """
        v = np.asarray(ssc, dtype=np.float64).reshape(-1)
        if v.size != 6:
            raise GeometryError(
                f"an ssc pose needs 6 numbers [x, y, z, roll, pitch, yaw], got {v.size}"
            )
        roll, pitch, yaw = np.deg2rad(v[3:])
        return cls(rotation_from_rpy(roll, pitch, yaw), v[:3])

    @property
    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous matrix, float64."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m

    def inverse(self) -> RigidTransform:
        rt = self.rotation.T
        return RigidTransform(rt, -rt @ self.translation)

    def compose(self, other: RigidTransform) -> RigidTransform:
        """``self ∘ other``: apply ``other`` first, then ``self``."""
        return RigidTransform(
            self.rotation @ other.rotation, self.rotation @ other.translation + self.translation
        )

    def __matmul__(self, other: RigidTransform) -> RigidTransform:
        return self.compose(other)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform points: ``(N, 3)`` (or ``(3,)``) in, same shape out, float64."""
        out = np.asarray(points, dtype=np.float64) @ self.rotation.T
        out += self.translation  # in place: a second large temporary costs more than the matmul
        return out

    def apply_direction(self, vectors: np.ndarray) -> np.ndarray:
        """Rotate direction vectors (no translation): ``(N, 3)`` or ``(3,)``."""
        return np.asarray(vectors, dtype=np.float64) @ self.rotation.T

    def allclose(self, other: RigidTransform, atol: float = 1e-9) -> bool:
        return bool(np.allclose(self.matrix, other.matrix, atol=atol))

    def __repr__(self) -> str:
        t = np.array2string(self.translation, precision=4)
        return f"RigidTransform(t={t}, R={np.array2string(self.rotation, precision=4)})"
