"""Depth as colour: the colour scales of every picture msdpn draws.

Depth is drawn with **turbo** by default (:data:`DEPTH_MAP`; Mikhailov, Google AI, 2019): near =
dark blue, through cyan, green and yellow, to far = dark red. A depth picture must let a reader
tell many depths apart, and turbo spans as many hues as the paper's jet, so it is as easy to read
as the paper's Fig. 2b; but jet's lightness jumps at its cyan and yellow, which draws false edges
across a smooth wall, and turbo's changes smoothly (it is perceptually far more uniform). viridis,
fully uniform, has too few hues for a depth range of tens of metres and shows single-pixel
laser hits poorly against an image.

**Errors** (``|prediction - ground truth|``) are drawn with **viridis** (:data:`ERROR_MAP`):
small = dark purple, large = yellow. An error has an order but no landmarks, and viridis' lightness
rises evenly with the value (and in grey print), so brighter always means worse; its colours
differ from turbo's, so an error panel is never read as depth.

The paper's scale stays available as ``colour_map="jet"``: jet reversed, near = red, far = blue
(Fig. 2b). Pixels without a value are black in every map. The scan overlay, the prediction
previews and the qualitative comparisons all colour through :func:`colourise_depth`, and the
pictures of :mod:`msdpn_bench.pictures` carry a colour bar naming the map and its range in metres.
"""

from __future__ import annotations

import cv2
import numpy as np
from msdpn_core.errors import MsdpnError

#: The default map of depth, and that of errors.
DEPTH_MAP, ERROR_MAP = "turbo", "viridis"


def _lut(code: int, reverse: bool = False) -> np.ndarray:
    """OpenCV's 256 colours of a map, as RGB, index 0 = the smallest value."""
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], code)[:, 0, ::-1]
    return np.ascontiguousarray(lut[::-1] if reverse else lut)


#: Every map by name, ``(256, 3)`` uint8 RGB, index 0 = ``vmin``. ``jet`` is the paper's: reversed,
#: so that near is red.
COLOUR_MAPS: dict[str, np.ndarray] = {
    "turbo": _lut(cv2.COLORMAP_TURBO),
    "viridis": _lut(cv2.COLORMAP_VIRIDIS),
    "jet": _lut(cv2.COLORMAP_JET, reverse=True),
}


#: What each map's two ends look like, in words: ``(smallest, largest)``.
COLOUR_WORDS: dict[str, tuple[str, str]] = {"turbo": ("dark blue", "dark red"), "viridis": ("dark purple", "yellow"),
                                            "jet": ("red", "blue")}


def describe_depth_colours(colour_map: str = DEPTH_MAP) -> str:
    """How a depth picture in ``colour_map`` reads, e.g. ``"turbo: near = dark blue, far = dark red"``."""
    colour_lut(colour_map)  # an unknown map: one line naming the known ones
    near, far = COLOUR_WORDS[colour_map]
    return f"{colour_map}: near = {near}, far = {far}"


def colour_lut(colour_map: str) -> np.ndarray:
    """The ``(256, 3)`` uint8 RGB colours of ``colour_map`` (:data:`COLOUR_MAPS`), smallest first."""
    try:
        return COLOUR_MAPS[colour_map]
    except KeyError:
        raise MsdpnError(f"unknown colour map {colour_map!r}; use one of {', '.join(COLOUR_MAPS)}") from None


def depth_range(*depths: np.ndarray | None) -> tuple[float, float]:
    """``(vmin, vmax)`` metres over the valid (finite, > 0) values of the first depth array that
    has any; ``(0, 1)`` when none has."""
    for d in depths:
        if d is None:
            continue
        valid = d[np.isfinite(d) & (d > 0)]
        if valid.size:
            lo, hi = float(valid.min()), float(valid.max())
            return lo, hi if hi > lo else lo + 1e-3
    return 0.0, 1.0


def colourise(values: np.ndarray, vmin: float, vmax: float, colour_map: str, valid: np.ndarray) -> np.ndarray:
    """Values, any shape ``S`` -> ``S + (3,)`` uint8 RGB of ``colour_map`` on ``[vmin, vmax]``
    (clipped), black where ``valid`` is false."""
    t = np.clip((np.nan_to_num(np.asarray(values, np.float64)) - vmin) / max(vmax - vmin, 1e-6), 0.0, 1.0)
    rgb = colour_lut(colour_map)[np.rint(t * 255).astype(np.int64)]
    rgb[~valid] = 0
    return rgb


def colourise_depth(depth: np.ndarray, vmin: float, vmax: float, colour_map: str = DEPTH_MAP) -> np.ndarray:
    """Depth in metres, any shape ``S`` -> ``S + (3,)`` uint8 RGB on the scale ``[vmin, vmax]``.

    ``vmin`` is the map's first colour (turbo: dark blue; the paper's jet: red), ``vmax`` its last
    (dark red; blue); values outside are clipped; no value (``<= 0``, NaN) is black.
    """
    d = np.asarray(depth, dtype=np.float64)
    return colourise(d, vmin, vmax, colour_map, np.isfinite(d) & (d > 0))
