"""Every colour the documentation names is the colour the code draws: each "near = X, far = Y"
(or "small = X, large = Y", "no value = X") of a page is read off the pictures as they are
rendered (the overlay, the prediction preview, the qualitative comparison) in the map it names."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from msdpn_bench.pictures import (
    BAR_WIDTH,
    GAP,
    TITLE_HEIGHT,
    comparison_rows,
    draw_row,
    preview_row,
    scan_overlay,
    stack,
)
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform
from msdpn_data.colour import COLOUR_MAPS, COLOUR_WORDS, describe_depth_colours
from msdpn_data.overlay import render_overlay

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").rglob("*.md")) + [ROOT / "README.md"]
#: The pages that describe a picture's colours, and must.
DESCRIBING = ("predict-export.md", "ros-node.md", "your-robot.md", "rosbag.md", "reproducing.md")
#: "turbo: near = dark blue, far = dark red", "viridis (small = dark purple, large = yellow", with
#: the map named at most 90 characters before the first "=".
DESCRIPTION = re.compile(r"\b(turbo|jet|viridis)\b[^=]{0,90}?\b(?:near|small) = ([a-z]+(?: [a-z]+)?), "
                         r"(?:far|large) = ([a-z]+(?: [a-z]+)?)\b")
NO_VALUE = re.compile(r"\bno (?:value|ground truth) = ([a-z]+)\b")
H, W = 40, 60


def looks(rgb: np.ndarray, name: str) -> bool:
    """Whether a pixel is the colour a page names ("dark blue", "yellow", ...)."""
    r, g, b = (int(c) for c in rgb)
    hue = {"red": r > g + 40 and r > b + 40, "blue": b > r and b > g + 30, "yellow": r > 150 and g > 150 and b < 100,
           "purple": r > g + 30 and b > g + 30, "black": max(r, g, b) < 20}[name.split()[-1]]
    return hue and (not name.startswith("dark ") or max(r, g, b) < 140)


def descriptions() -> list[tuple[str, str, str, str]]:
    """``(page, map, smallest's colour, largest's colour)`` of every description in the docs."""
    found = []
    for page in PAGES:
        text = " ".join(page.read_text().split())
        found += [(page.name, *m.groups()) for m in DESCRIPTION.finditer(text)]
    return found


def ramp() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A ground truth from 1 m (left) to 9 m (right) with its top rows missing, a prediction off
    by 0 (left) to 2 m (right), and an image."""
    u = np.broadcast_to(np.arange(W), (H, W))
    gt = (1.0 + 8.0 * u / (W - 1)).astype(np.float32)
    gt[:5] = 0
    pred = (gt + 2.0 * u / (W - 1)).astype(np.float32)
    return gt, pred, np.full((H, W, 3), 120, np.uint8)


def panel(picture: np.ndarray, k: int, row: int = 0) -> np.ndarray:
    """Panel ``k`` of a row of equal panels, bars after the 4th (a preview with ground truth)."""
    left = k * (W + GAP) + (BAR_WIDTH + GAP if k > 3 else 0)
    top = row * (TITLE_HEIGHT + H + GAP) + TITLE_HEIGHT
    return picture[top:top + H, left:left + W]


def drawn(colour_map: str) -> dict[str, np.ndarray]:
    """The smallest and largest value's pixels of each picture drawn with ``colour_map`` (depth)
    and of the error panels (viridis), and a pixel without a value."""
    gt, pred, rgb = ramp()
    out = {}
    preview = draw_row(preview_row(rgb, np.zeros((H, W), np.float32), gt, gt, (1.0, 9.0), colour_map))
    out["preview near"], out["preview far"] = panel(preview, 2)[20, 0], panel(preview, 2)[20, -1]
    out["preview no value"] = panel(preview, 3)[0, 0]
    errors = draw_row(preview_row(rgb, np.zeros((H, W), np.float32), pred, gt, (1.0, 9.0), colour_map))
    out["error small"], out["error large"] = panel(errors, 4)[20, 0], panel(errors, 4)[20, -1]
    out["error no value"] = panel(errors, 4)[0, 0]
    grid = stack(comparison_rows(scan_overlay(rgb, gt, 1.0, 9.0, colour_map), gt, [gt], ["x"], (1.0, 9.0),
                                 colour_map), min_width=1)
    out["comparison near"], out["comparison far"] = panel(grid, 1)[20, 0], panel(grid, 1)[20, -1]
    camera = PinholeCamera(fx=50.0, fy=50.0, cx=29.5, cy=19.5, width=W, height=H)
    to_camera = RigidTransform(np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]), [0.0, 0.1, 0.0])
    scan = LaserScan(np.linspace(1.0, 5.0, 9, dtype=np.float32), -0.4, 0.1, 0.05, 30.0)
    ov = render_overlay(rgb, scan, camera, to_camera, radius=1, colour_map=colour_map)
    near, far = np.argmin(ov.depth), np.argmax(ov.depth)
    out["overlay near"] = ov.image[ov.v[near], ov.u[near], ::-1]  # BGR -> RGB
    out["overlay far"] = ov.image[ov.v[far], ov.u[far], ::-1]
    return out


def test_every_picture_page_describes_its_colours() -> None:
    pages = {page for page, *_ in descriptions()}
    assert set(DESCRIBING) <= pages, f"no colour description on {sorted(set(DESCRIBING) - pages)}"


@pytest.mark.parametrize(("page", "colour_map", "smallest", "largest"), descriptions())
def test_the_colours_the_docs_name_are_drawn(page: str, colour_map: str, smallest: str, largest: str) -> None:
    if colour_map == "viridis":  # the error panels
        pixels = drawn("turbo")
        ends = [(pixels["error small"], smallest), (pixels["error large"], largest)]
    else:
        pixels = drawn(colour_map)
        ends = [(pixels[f"{what} near"], smallest) for what in ("preview", "comparison", "overlay")]
        ends += [(pixels[f"{what} far"], largest) for what in ("preview", "comparison", "overlay")]
    for rgb, name in ends:
        assert looks(rgb, name), f"{page}: {colour_map}'s {name!r} is drawn as RGB {tuple(int(c) for c in rgb)}"
    assert COLOUR_WORDS[colour_map] == (smallest, largest), f"{page}: msdpn_data.colour.COLOUR_WORDS says otherwise"


def test_no_value_is_black_as_the_docs_say() -> None:
    said = {m for page in PAGES for m in NO_VALUE.findall(" ".join(page.read_text().split()))}
    assert said == {"black"}, said
    pixels = drawn("turbo")
    assert looks(pixels["preview no value"], "black") and looks(pixels["error no value"], "black")


def test_the_maps_ends_and_what_the_overlay_prints() -> None:
    for name, (smallest, largest) in COLOUR_WORDS.items():
        assert looks(COLOUR_MAPS[name][0], smallest) and looks(COLOUR_MAPS[name][-1], largest), name
    assert describe_depth_colours() == "turbo: near = dark blue, far = dark red"
    assert describe_depth_colours("jet") == "jet: near = red, far = blue"
