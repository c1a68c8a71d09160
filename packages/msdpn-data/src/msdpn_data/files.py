"""Reading a frame's own files: a colour image, a 16-bit depth PNG, one 2D scan.

The converters read datasets' images with these; ``msdpn-bench predict`` reads a robot's frame
with them. Every problem raises a :class:`SourceFileError` subclass whose message names the file
and the problem, so a command-line tool prints it as one line.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
from msdpn_core.calibration import LaserSpec
from msdpn_core.camera import size_text
from msdpn_core.errors import MsdpnError, one_line
from msdpn_core.scan import LaserScan

from msdpn_data.depth_encoding import decode_depth, decode_kitti_depth


class SourceFileError(MsdpnError):
    """A source file is missing, malformed or inconsistent. The message names the file."""

    def __init__(self, path: object, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = path
        self.problem = problem


class MissingSourceError(SourceFileError):
    """A file or folder that is needed does not exist."""


class TruncatedFileError(SourceFileError):
    """A binary file ends in the middle of a record."""


class EmptyScanError(SourceFileError):
    """A scan file (or a whole scan log) holds no measurement."""


class SourceFormatError(SourceFileError):
    """A text or image file cannot be parsed, or holds the wrong kind of data."""


def require_file(path: Path, what: str) -> Path:
    """``path`` if it is a file, else :class:`MissingSourceError` naming ``what``."""
    if not Path(path).is_file():
        raise MissingSourceError(path, f"{what} not found")
    return Path(path)


def require_dir(path: Path, what: str) -> Path:
    """``path`` if it is a folder, else :class:`MissingSourceError` naming ``what``."""
    if not Path(path).is_dir():
        raise MissingSourceError(path, f"{what} folder not found")
    return Path(path)


def _check_size(path: Path, shape: tuple[int, ...], size: tuple[int, int] | None, what: str,
                against: str = "the rig camera") -> None:
    if size is not None and shape[:2] != tuple(size):
        raise SourceFormatError(path, f"{what} is {size_text(shape[:2])}, but {against} is "
                                f"{size_text(size)} (HxW)")


def read_color_image(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """A colour (or grey) image file as ``(H, W, 3)`` uint8 RGB.

    Grey images are replicated to three channels, an alpha channel is dropped and 16-bit images
    keep their high byte (some cameras store 16 bits per channel).

    Args:
        path: any image file OpenCV reads (PNG, JPEG, ...).
        size: the ``(H, W)`` the image must have (the rig camera's), or ``None``.
    """
    path = require_file(path, "image")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise SourceFormatError(path, "not a readable image")
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise SourceFormatError(path, f"expected an 8- or 16-bit image, got {img.dtype}")
    _check_size(path, img.shape, size, "image")
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2)
    return np.ascontiguousarray(img[:, :, 2::-1])  # BGR(A) -> RGB


#: A PNG file's first bytes: its signature, then the IHDR chunk's length and type.
_PNG_HEAD = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR"


def image_size(path: Path) -> tuple[int, int]:
    """``(H, W)`` of an image file: a PNG's from its header (no pixel decoded; a KITTI frame's
    decode takes about 10 ms), any other as :func:`read_color_image` reads it."""
    path = require_file(path, "image")
    with open(path, "rb") as fh:
        head = fh.read(len(_PNG_HEAD) + 8)
    if head.startswith(_PNG_HEAD) and len(head) == len(_PNG_HEAD) + 8:
        width, height = int.from_bytes(head[-8:-4], "big"), int.from_bytes(head[-4:], "big")
        return height, width
    return read_color_image(path).shape[:2]  # type: ignore[return-value]


def read_depth_png(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """A 16-bit single-channel PNG of millimetres as ``(H, W)`` float32 metres, 0 = no value.

    Args:
        path: the PNG.
        size: the ``(H, W)`` it must have (the rig camera's), or ``None``.
    """
    img = _read_uint16(path, "depth", "in millimetres")
    _check_size(path, img.shape, size, "depth")
    return decode_depth(img)


def read_kitti_depth_png(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """A KITTI depth completion PNG (``groundtruth``, ``velodyne_raw``) as ``(H, W)`` float32
    metres: 16-bit, depth = value / 256 m, 0 = none.

    Args:
        path: the PNG.
        size: the ``(H, W)`` it must have (its image's), or ``None``.
    """
    img = _read_uint16(path, "KITTI depth", "of 1/256 m")
    _check_size(path, img.shape, size, "KITTI depth", "its image")
    return decode_kitti_depth(img)


def _read_uint16(path: Path, what: str, unit: str) -> np.ndarray:
    """A 16-bit single-channel PNG's values, checked, else one :class:`SourceFormatError`."""
    path = require_file(path, f"{what} image")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise SourceFormatError(path, "not a readable image (truncated?)")
    if img.dtype != np.uint16 or img.ndim != 2:
        channels = 1 if img.ndim == 2 else img.shape[2]
        bits = f"{img.dtype.itemsize * 8}-bit"
        raise SourceFormatError(path, f"{what} must be a 16-bit single-channel PNG {unit}, got "
                                f"{bits} {img.dtype} with {channels} channel{'s' * (channels != 1)}")
    return img


def read_scan_file(path: Path, laser: LaserSpec) -> LaserScan:
    """One scan's ranges, in the geometry of ``laser`` (a rig file's laser).

    Formats, by suffix:

    - ``.npy``: a 1-D float array of ``laser.beams`` ranges in metres (no pickles).
    - ``.csv`` / ``.txt``: the ranges in metres, beam 0 first, separated by commas, spaces or
      newlines; ``nan``, ``inf`` or an empty field mean no return; lines starting with ``#``
      are comments; a comma at the end of a line is ignored.
    - ``.json``: a list of ranges (``null`` = no return), or an object with ``"ranges"`` and,
      optionally, ``angle_min``, ``angle_increment``, ``range_min``, ``range_max`` (a ROS
      LaserScan message as JSON), which must then agree with ``laser``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    readers = {".npy": lambda: np.load(path, allow_pickle=False), ".csv": lambda: _text_ranges(path),
               ".txt": lambda: _text_ranges(path), ".json": lambda: _json_ranges(path, laser)}
    if suffix not in readers:
        raise SourceFormatError(path, f"unknown scan format {suffix!r}; use .csv, .txt, .npy or .json")
    try:
        ranges = np.asarray(readers[suffix]())
    except MsdpnError:
        raise
    except FileNotFoundError:
        raise MissingSourceError(path, "no such scan file") from None
    except (OSError, ValueError) as exc:
        raise SourceFormatError(path, f"not a readable {suffix[1:]} scan ({one_line(exc)})") from None
    if ranges.ndim != 1 or not (np.issubdtype(ranges.dtype, np.floating) or np.issubdtype(ranges.dtype, np.integer)):
        raise SourceFormatError(path, f"expected a 1-D array of ranges, got {ranges.dtype} {ranges.shape}")
    if ranges.size != laser.beams:
        raise SourceFormatError(path, f"{ranges.size} ranges, but the rig's laser has {laser.beams} beams")
    return laser.scan(ranges.astype(np.float32))


def _text_ranges(path: Path) -> np.ndarray:
    values = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if line.lstrip().startswith("#"):
            continue
        # commas separate fields (an empty one is no return); otherwise whitespace does
        line = line.rstrip().removesuffix(",")  # a trailing comma ends a line, it is no field
        items = line.split(",") if "," in line else line.split()
        for item in (i.strip() for i in items):
            try:
                values.append(float(item) if item else math.nan)
            except ValueError:
                raise SourceFormatError(path, f"line {n}: {item!r} is not a range in metres") from None
    return np.asarray(values, dtype=np.float64)


def _json_ranges(path: Path, laser: LaserSpec) -> np.ndarray:
    data = json.loads(path.read_text())
    if isinstance(data, dict):
        if "ranges" not in data:
            raise SourceFormatError(path, "a JSON scan object needs a 'ranges' list")
        for key in ("angle_min", "angle_increment", "range_min", "range_max"):
            if key in data and not math.isclose(float(data[key]), getattr(laser, key), rel_tol=1e-6, abs_tol=1e-9):
                raise SourceFormatError(f"{path} [{key}]", f"{data[key]} disagrees with the rig file's laser "
                                        f"({getattr(laser, key)})")
        data = data["ranges"]
    if not isinstance(data, list):
        raise SourceFormatError(path, "expected a list of ranges or an object with 'ranges'")
    try:
        return np.asarray([math.nan if v is None else float(v) for v in data], dtype=np.float64)
    except (TypeError, ValueError):
        raise SourceFormatError(path, "every range must be a number or null") from None
