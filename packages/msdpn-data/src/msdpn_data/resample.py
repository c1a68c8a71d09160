"""Resampling images between two cameras that see the same rays.

Crop, resize, zoom, rotation about the optical axis and the horizontal mirror all keep
camera-frame z, so the map between the pixels of two such cameras is affine:
``[u' v' 1]^T = K' M K^-1 [u v 1]^T``. The views shrink colour by whole-block area averaging, then
resample it bilinearly into the exact target camera, and resample depth by nearest neighbour, so
no depth is ever interpolated across an edge.
"""

from __future__ import annotations

import cv2
import numpy as np
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import GeometryError


def pixel_map(
    source: PinholeCamera, target: PinholeCamera, camera_map: np.ndarray | None = None
) -> np.ndarray:
    """The ``(2, 3)`` affine map from ``source`` pixels to ``target`` pixels.

    Args:
        source, target: the two cameras.
        camera_map: ``(3, 3)`` linear map from the source camera frame to the target's (a
            rotation about z and/or a mirror of x); identity when ``None``.
    """
    m = np.eye(3) if camera_map is None else np.asarray(camera_map, dtype=np.float64)
    h = target.K @ m @ np.linalg.inv(source.K)
    if np.abs(h[2] - [0.0, 0.0, 1.0]).max() > 1e-9:
        raise GeometryError("camera map changes depth; the pixel map would not be affine")
    return h[:2]


def invert_affine(affine: np.ndarray) -> np.ndarray:
    """Inverse of a ``(2, 3)`` affine pixel map."""
    return cv2.invertAffineTransform(np.asarray(affine, dtype=np.float64))


def warp_nearest(image: np.ndarray, target_to_source: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour resampling: output pixel ``p`` takes ``image[round(A p)]``, 0 outside.

    Args:
        image: ``(H0, W0)`` depth: float32, uint16 or uint32 (the store's millimetres), ...
        target_to_source: ``(2, 3)`` map from output pixels to ``image`` pixels.
        size: output ``(H, W)``.
    """
    h, w = size
    # OpenCV cannot warp 32-bit integers; nearest neighbour only copies, so warp their bits as
    # float32 (0 stays 0).
    bits = image.dtype if image.dtype in (np.uint32, np.int32) else None
    out = cv2.warpAffine(
        image.view(np.float32) if bits else image, target_to_source, (w, h),
        flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT, borderValue=0,
    )
    return out.view(bits) if bits else out


def warp_linear(
    image: np.ndarray, target_to_source: np.ndarray, size: tuple[int, int], *, replicate: bool = False
) -> np.ndarray:
    """Bilinear resampling of a colour image ``(H0, W0, 3)``; returns ``(H, W, 3)``.

    Outside the source the result is black, or the nearest edge pixel with ``replicate``.
    """
    h, w = size
    border = cv2.BORDER_REPLICATE if replicate else cv2.BORDER_CONSTANT
    return cv2.warpAffine(
        image, target_to_source, (w, h),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=border, borderValue=0,
    )


def reduction(
    box: tuple[int, int, int, int], size: tuple[int, int]
) -> tuple[tuple[int, int, int, int], tuple[int, int]]:
    """The whole-factor area reduction that shrinks ``box`` toward ``size`` without passing it.

    Args:
        box: ``(top, left, height, width)`` of the source region.
        size: the final ``(H, W)``.

    Returns:
        The region ``(top, left, ky * h, kx * w)`` to average (the box, less up to ``k - 1``
        trailing rows and columns) and the reduced size ``(h, w)``, with ``ky = height // H`` and
        ``kx = width // W`` (at least 1). Averaging whole ``k x k`` blocks is OpenCV's fast path
        and exactly the camera's :meth:`PinholeCamera.resize` by ``1 / k``.
    """
    top, left, height, width = box
    ky, kx = max(1, height // size[0]), max(1, width // size[1])
    h, w = height // ky, width // kx
    return (top, left, ky * h, kx * w), (h, w)


def area_reduce(image: np.ndarray, region: tuple[int, int, int, int], size: tuple[int, int]) -> np.ndarray:
    """Crop ``region`` ``(top, left, height, width)`` and average it down to ``size`` ``(h, w)``,
    which must divide it exactly (see :func:`reduction`)."""
    top, left, height, width = region
    sub = image[top : top + height, left : left + width]
    if (height, width) == tuple(size):
        return sub
    return cv2.resize(sub, (size[1], size[0]), interpolation=cv2.INTER_AREA)


def depth_in_camera(depth: np.ndarray, source: PinholeCamera, target: PinholeCamera) -> np.ndarray:
    """Depth seen by ``source`` in the pixels of ``target``, a camera of the same rays (one is a
    crop and resize of the other): how a prediction made at a model's size is brought back to
    the input camera's, pixel for pixel aligned with its colour image.

    Each target pixel takes the source depth at the point its centre maps to (``pixel_map``,
    exact in float64), interpolated bilinearly between the four source pixels around it (a
    model's output is a smooth field, upsampled bilinearly in its own decoder: this adds no edge
    that was not there, where nearest neighbour would add blocks of the scale factor's size);
    within half a source pixel of the source image's edge the edge pixels are extended; a
    target pixel whose centre falls outside the source image (outside a crop) gets no value, 0.

    Args:
        depth: ``(h, w)`` float32 metres, of ``source``'s size.
        source, target: the two cameras.

    Returns:
        ``(H, W)`` float32 metres, of ``target``'s size.
    """
    m = pixel_map(target, source)
    if abs(m[0, 1]) > 1e-12 or abs(m[1, 0]) > 1e-12:
        raise GeometryError("the cameras are not a crop and resize of each other (their pixel map mixes u and v)")
    (h, w), (sh, sw) = target.size, source.size
    x, x_inside = _axis(m[0, 0], m[0, 2], w, sw)
    y, y_inside = _axis(m[1, 1], m[1, 2], h, sh)
    d = np.asarray(depth, np.float32)
    rows = d[:, x[0]] * (1 - x[2]) + d[:, x[1]] * x[2]  # (sh, W): along u first, then along v
    out = rows[y[0]] * (1 - y[2])[:, None] + rows[y[1]] * y[2][:, None]
    out[~y_inside] = 0.0
    out[:, ~x_inside] = 0.0
    return out.astype(np.float32, copy=False)


def _axis(scale: float, shift: float, n: int, source_n: int) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """Along one axis, for each of ``n`` target pixels: the two source pixels around the point its
    centre maps to (``scale * i + shift``) and the weight of the second, and whether it falls in
    the source image (the edge pixels extend half a pixel)."""
    at = scale * np.arange(n, dtype=np.float64) + shift
    inside = (at >= -0.5) & (at <= source_n - 0.5)
    at = np.clip(at, 0, source_n - 1)
    lo = np.minimum(at.astype(np.intp), max(source_n - 2, 0))
    hi = np.minimum(lo + 1, source_n - 1)
    return (lo, hi, (at - lo).astype(np.float32)), inside
