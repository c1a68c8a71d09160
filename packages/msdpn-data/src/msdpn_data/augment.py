"""Training augmentation as a change of the sensor geometry.

Scale, rotation and flip are not image warps applied after the fact: each one changes the camera
(intrinsics, and for rotation and flip the extrinsics), and the view then renders the image, the
ground truth and the scan inputs in that changed geometry. The image and the ground truth are
resampled through the exact pixel map the geometry implies, and ``proj-d`` and ``ref-d`` are
recomputed from the scan, so all of them agree to rounding. Colour jitter touches the image only.

All three geometric changes keep camera-frame z, so the pixel map between the base view and the
augmented one is affine (see :func:`msdpn_data.resample.pixel_map`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import MsdpnError
from msdpn_core.transform import RigidTransform

#: Mirror of the camera frame through its y-z plane (x -> -x), paired with ``u' = W - 1 - u``.
CAMERA_MIRROR = np.diag([-1.0, 1.0, 1.0])
#: Mirror of the laser frame through its x-z plane (y -> -y), what ``LaserScan.mirrored`` does.
LASER_MIRROR = np.diag([1.0, -1.0, 1.0])
#: ITU-R 601 luma weights, R, G, B (what torchvision's grayscale uses).
_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


class AugmentError(MsdpnError, ValueError):
    """An invalid augmentation setting."""


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges of the random training augmentation (defaults: sparse-to-dense's).

    Attributes:
        scale: ``(low, high)`` zoom factor drawn uniformly; ``s > 1`` magnifies about the image
            centre (the focal lengths grow by ``s``; the output size stays).
        rotation_deg: the in-plane rotation is drawn uniformly in ``[-r, r]`` degrees, a rotation
            of the camera about its optical axis.
        flip_probability: probability of a horizontal mirror of image, camera and scan.
        brightness, contrast, saturation: colour jitter strengths ``j``; each factor is drawn
            uniformly in ``[max(0, 1 - j), 1 + j]`` (torchvision's convention).
        divide_depth_by_scale: ``False`` (default) keeps metric depth: zooming is a longer focal
            length and depth does not change. ``True`` follows sparse-to-dense and divides the
            ground truth, ``proj-d`` and ``ref-d`` by ``s``.
    """

    scale: tuple[float, float] = (1.0, 1.5)
    rotation_deg: float = 5.0
    flip_probability: float = 0.5
    brightness: float = 0.4
    contrast: float = 0.4
    saturation: float = 0.4
    divide_depth_by_scale: bool = False

    def __post_init__(self) -> None:
        lo, hi = self.scale
        if not (0 < lo <= hi):
            raise AugmentError(f"augment scale range must satisfy 0 < low <= high, got {self.scale}")
        if not (0 <= self.rotation_deg < 90):
            raise AugmentError(f"augment rotation_deg must be in [0, 90), got {self.rotation_deg}")
        if not (0 <= self.flip_probability <= 1):
            raise AugmentError(f"augment flip_probability must be in [0, 1], got {self.flip_probability}")
        for name in ("brightness", "contrast", "saturation"):
            if not (getattr(self, name) >= 0):
                raise AugmentError(f"augment {name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class Augmentation:
    """One drawn augmentation: the zoom ``scale``, ``angle`` (radians), ``flip`` and colour factors."""

    scale: float = 1.0
    angle: float = 0.0
    flip: bool = False
    brightness: float = 1.0
    contrast: float = 1.0
    saturation: float = 1.0

    @property
    def moves_geometry(self) -> bool:
        """Whether the camera changes (otherwise the base view is used as is)."""
        return self.scale != 1.0 or self.angle != 0.0 or self.flip

    @property
    def jitters_colour(self) -> bool:
        return (self.brightness, self.contrast, self.saturation) != (1.0, 1.0, 1.0)


def draw_augmentation(config: AugmentConfig, rng: np.random.Generator) -> Augmentation:
    """Draw one augmentation; always consumes the same numbers from ``rng`` (six uniforms)."""
    u = rng.random(6)
    lo, hi = config.scale
    r = np.deg2rad(config.rotation_deg)

    def factor(strength: float, x: float) -> float:
        low = max(0.0, 1.0 - strength)
        return float(low + x * (1.0 + strength - low))

    return Augmentation(
        scale=float(lo + u[0] * (hi - lo)),
        angle=float(-r + u[1] * 2 * r),
        flip=bool(u[2] < config.flip_probability),
        brightness=factor(config.brightness, u[3]),
        contrast=factor(config.contrast, u[4]),
        saturation=factor(config.saturation, u[5]),
    )


@dataclass(frozen=True, eq=False)
class SampleGeometry:
    """The geometry a sample is rendered in.

    Attributes:
        camera: intrinsics and output size.
        laser_to_camera: laser-frame points to this camera's frame.
        gravity: ``(3,)`` unit vector pointing down, in this (possibly mirrored) laser frame.
        mirrored: whether the scan must be mirrored (``LaserScan.mirrored``) to live in it.
        camera_map: ``(3, 3)`` linear map from the base camera frame to this camera frame.
        depth_factor: multiply rendered depths by this (``1 / s`` under ``divide_depth_by_scale``).
    """

    camera: PinholeCamera
    laser_to_camera: RigidTransform
    gravity: np.ndarray
    mirrored: bool = False
    camera_map: np.ndarray = field(default_factory=lambda: np.eye(3))
    depth_factor: float = 1.0


def zoom(camera: PinholeCamera, s: float) -> PinholeCamera:
    """Intrinsics magnified by ``s`` about the image centre, same image size.

    Pixel map ``u' = s (u - c) + c`` with ``c = ((W - 1) / 2, (H - 1) / 2)``.
    """
    cu, cv = (camera.width - 1) / 2, (camera.height - 1) / 2
    return PinholeCamera(
        fx=camera.fx * s, fy=camera.fy * s, skew=camera.skew * s,
        cx=s * camera.cx + (1 - s) * cu, cy=s * camera.cy + (1 - s) * cv,
        width=camera.width, height=camera.height,
    )


def optical_axis_rotation(angle: float) -> np.ndarray:
    """``(3, 3)`` rotation of camera-frame points by ``angle`` radians about +z (the optical axis).

    With x right and y down, a positive angle turns the image content clockwise on screen.
    """
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mirror_extrinsics(laser_to_camera: RigidTransform) -> RigidTransform:
    """Extrinsics between the mirrored laser frame and the mirrored camera frame.

    With ``p_c' = F_c p_c`` and ``p_l' = F_l p_l``: ``p_c' = F_c R F_l p_l' + F_c t``, so
    ``R' = F_c R F_l`` (a proper rotation: both mirrors have det -1) and ``t' = F_c t``.
    """
    r, t = laser_to_camera.rotation, laser_to_camera.translation
    return RigidTransform(CAMERA_MIRROR @ r @ LASER_MIRROR, CAMERA_MIRROR @ t)


def augmented_geometry(base: SampleGeometry, aug: Augmentation, *, divide_depth: bool = False) -> SampleGeometry:
    """Apply zoom, then rotation about the optical axis, then the mirror, to ``base``."""
    camera = zoom(base.camera, aug.scale) if aug.scale != 1.0 else base.camera
    m = optical_axis_rotation(aug.angle)
    t = RigidTransform(m, np.zeros(3)) @ base.laser_to_camera
    gravity = base.gravity
    if aug.flip:
        camera = camera.flip_horizontal()
        t = mirror_extrinsics(t)
        gravity = LASER_MIRROR @ gravity
        m = CAMERA_MIRROR @ m
    return SampleGeometry(
        camera=camera, laser_to_camera=t, gravity=gravity, mirrored=aug.flip,
        camera_map=m, depth_factor=1.0 / aug.scale if divide_depth else 1.0,
    )


def jitter_colour(rgb: np.ndarray, aug: Augmentation) -> np.ndarray:
    """Brightness, then contrast, then saturation, clipped to ``[0, 1]`` once at the end.

    Args:
        rgb: ``(H, W, 3)`` float32 in ``[0, 1]``, modified in place.

    Returns:
        ``rgb``.
    """
    if aug.brightness != 1.0:
        rgb *= np.float32(aug.brightness)
    if aug.contrast != 1.0:
        mean = float((rgb @ _LUMA).mean())
        rgb *= np.float32(aug.contrast)
        rgb += np.float32((1 - aug.contrast) * mean)
    if aug.saturation != 1.0:
        gray = (rgb @ _LUMA)[..., None]
        gray *= np.float32(1 - aug.saturation)
        rgb *= np.float32(aug.saturation)
        rgb += gray
    np.clip(rgb, 0.0, 1.0, out=rgb)
    return rgb
