"""Pinhole camera intrinsics (the paper's K, with skew) and their updates under resize and crop.

Image sizes are written ``HxW``, height first, as array shapes and ``data.size`` have them
(:func:`size_text`); the paper writes its input size W x H, 304x228, which is 228x304 here.

Pixel convention: integer pixel coordinates are pixel *centres*; the image spans
``[-0.5, W - 0.5] x [-0.5, H - 0.5]`` (the OpenCV convention). Under that convention resizing an
image by ``s`` maps a coordinate ``u`` to ``(u + 0.5) * s - 0.5``, which is what ``cv2.resize``
does, so projecting and then resizing equals resizing the intrinsics and then projecting.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from msdpn_core.errors import GeometryError


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics ``K = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`` (pixels) and image size."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    skew: float = 0.0

    def __post_init__(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy, self.skew)
        if not all(np.isfinite(v) for v in values):
            raise GeometryError(f"camera intrinsics must be finite, got {values}")
        if self.fx <= 0 or self.fy <= 0:
            raise GeometryError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if int(self.width) != self.width or int(self.height) != self.height:
            raise GeometryError(f"image size must be whole pixels, got {self.height}x{self.width} (HxW)")
        if self.width <= 0 or self.height <= 0:
            raise GeometryError(f"image size must be positive, got {self.height}x{self.width} (HxW)")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        for name in ("fx", "fy", "cx", "cy", "skew"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @classmethod
    def from_matrix(cls, matrix: np.ndarray, width: int, height: int) -> PinholeCamera:
        """Build from a 3x3 ``K`` or a 3x4 projection ``P = K [R | t]``.

        For a 3x4 matrix only the left 3x3 block is used, and it must be upper triangular (a
        rectified projection such as KITTI's ``P2``); its last column belongs to the extrinsics.
        """
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape not in ((3, 3), (3, 4)):
            raise GeometryError(f"intrinsic matrix must be 3x3 or 3x4, got shape {m.shape}")
        k = m[:, :3]
        if abs(k[2, 2]) < 1e-12:
            raise GeometryError("intrinsic matrix has K[2, 2] == 0")
        k = k / k[2, 2]
        if abs(k[1, 0]) > 1e-9 or abs(k[2, 0]) > 1e-9 or abs(k[2, 1]) > 1e-9:
            raise GeometryError(f"intrinsic matrix must be upper triangular, got\n{k}")
        return cls(
            fx=k[0, 0], fy=k[1, 1], cx=k[0, 2], cy=k[1, 2], skew=k[0, 1], width=width, height=height
        )

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the paper's name
        """The 3x3 intrinsic matrix, float64."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def size(self) -> tuple[int, int]:
        """``(height, width)`` in pixels, the order of array shapes."""
        return self.height, self.width

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project camera-frame points to continuous pixel coordinates (Eq. 2).

        Args:
            points: ``(N, 3)`` points in the camera frame, metres (x right, y down, z forward).

        Returns:
            ``uv`` ``(N, 2)`` float64 pixel coordinates and ``z`` ``(N,)`` depth in metres.
            Points with ``z <= 0`` get ``nan`` coordinates.
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(z > 0, p[:, 0] / z, np.nan)
            y = np.where(z > 0, p[:, 1] / z, np.nan)
        u = self.fx * x + self.skew * y + self.cx
        v = self.fy * y + self.cy
        return np.stack([u, v], axis=1), z

    def unproject(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Back-project pixels with depth to camera-frame points.

        Args:
            uv: ``(N, 2)`` pixel coordinates.
            depth: ``(N,)`` depth (z) in metres.

        Returns:
            ``(N, 3)`` points in the camera frame, metres.
        """
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        z = np.asarray(depth, dtype=np.float64).reshape(-1)
        y = (uv[:, 1] - self.cy) / self.fy
        x = (uv[:, 0] - self.cx - self.skew * y) / self.fx
        return np.stack([x * z, y * z, z], axis=1)

    def pixel_rays(self) -> np.ndarray:
        """Rays through every pixel centre, scaled to unit depth.

        Returns:
            ``(H, W, 3)`` float64 directions ``(x/z, y/z, 1)`` in the camera frame.
        """
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        y = (v - self.cy) / self.fy
        x = (u - self.cx - self.skew * y) / self.fx
        return np.stack([x, y, np.ones_like(x)], axis=-1)

    def scale(self, sx: float, sy: float | None = None) -> PinholeCamera:
        """Intrinsics of the image resized by factors ``sx`` (and ``sy``, default ``sx``).

        The new size is rounded to whole pixels; the factors used for K are the exact ratios of
        new to old size, so the result matches ``cv2.resize`` to that size.
        """
        sy = sx if sy is None else sy
        return self.resize(max(1, round(self.width * sx)), max(1, round(self.height * sy)))

    def resize(self, width: int, height: int) -> PinholeCamera:
        """Intrinsics of the image resized to ``width x height`` pixels."""
        sx, sy = width / self.width, height / self.height
        return PinholeCamera(
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
            skew=self.skew * sx,
            width=width,
            height=height,
        )

    def crop(self, left: int, top: int, width: int, height: int) -> PinholeCamera:
        """Intrinsics of the sub-image ``[top:top+height, left:left+width]``."""
        if left < 0 or top < 0 or left + width > self.width or top + height > self.height:
            raise GeometryError(
                f"crop of {height}x{width} at (top {top}, left {left}) exceeds the "
                f"{self.height}x{self.width} image (HxW)"
            )
        return PinholeCamera(
            fx=self.fx,
            fy=self.fy,
            cx=self.cx - left,
            cy=self.cy - top,
            skew=self.skew,
            width=width,
            height=height,
        )

    def flip_horizontal(self) -> PinholeCamera:
        """Intrinsics of the mirrored image ``u' = W - 1 - u`` paired with ``x' = -x``.

        Mirroring the image and negating camera-frame x keeps the projection consistent; the
        skew changes sign.
        """
        return PinholeCamera(
            fx=self.fx,
            fy=self.fy,
            cx=self.width - 1 - self.cx,
            cy=self.cy,
            skew=-self.skew,
            width=self.width,
            height=self.height,
        )


def size_text(size: tuple[int, int]) -> str:
    """``(H, W)`` pixels as every message and flag writes a size: ``"228x304"``, height first."""
    return f"{int(size[0])}x{int(size[1])}"


def keeps_aspect(source: tuple[int, int], size: tuple[int, int]) -> bool:
    """True when resizing an image of ``source`` ``(H, W)`` pixels to ``size`` ``(H, W)`` keeps
    its aspect ratio to within a pixel: ``fx`` and ``fy`` then scale alike, where any other
    size stretches the image one way and gives them different scales.

    Exactly: the height of ``size`` is less than a pixel from the source's height scaled as the
    width is, or its width less than a pixel from the source's width scaled as the height is.
    """
    (h0, w0), (h, w) = source, size
    return abs(h - h0 * w / w0) < 1 or abs(w - w0 * h / h0) < 1


def aspect_size(source: tuple[int, int], width: int) -> tuple[int, int]:
    """``(H, W)``: the size ``width`` pixels wide with the aspect ratio of ``source`` ``(H, W)``."""
    return max(1, round(source[0] * width / source[1])), int(width)
