"""``msdpn-data overlay STORE --frame N``: the scan drawn on the image, to check the extrinsics."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("overlay")
@click.argument("store", type=click.Path(path_type=Path))
@click.option("--frame", "index", type=int, required=True, help="Frame index in the store (0-based).")
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="PNG to write; default STORE-NAME_frame-N.png in the current folder.")
@click.option("--radius", type=click.IntRange(min=1), default=None, help="Dot radius in pixels.")
@click.option("--colour-map", type=click.Choice(["turbo", "jet"]), default="turbo", show_default=True,
              help="The dots' colours: turbo (near = dark blue, far = dark red) or the paper's jet "
                   "(near = red, far = blue).")
def command(store: Path, index: int, out: Path | None, radius: int | None, colour_map: str) -> None:
    """Write a picture of frame N's scan projected onto its image, coloured by depth."""
    import cv2

    from msdpn_data.colour import describe_depth_colours
    from msdpn_data.overlay import render_overlay
    from msdpn_data.store import open_store
    from msdpn_data.store.errors import StoreError

    s = open_store(store)
    if not -len(s) <= index < len(s):
        raise StoreError(f"{store}: frame {index} does not exist; the store has {len(s)} frames")
    f = s[index]
    ov = render_overlay(f.rgb, f.scan, f.camera, f.laser_to_camera, radius=radius, colour_map=colour_map)
    out = out or Path(f"{Path(store).stem}_frame-{index % len(s)}.png")
    if out.suffix.lower() != ".png":
        raise click.BadParameter(f"{out}: the overlay is written as PNG; use a .png name", param_hint="--out")
    if not cv2.imwrite(str(out), ov.image):
        raise StoreError(f"{out}: cannot write the picture")
    text = f"{out}: frame {f.index} ({f.sequence}/{f.key}), {len(ov.u)} of {ov.beams} valid beams in the image"
    if len(ov.u):
        text += (f", rows {int(ov.v.min())}-{int(ov.v.max())} of {f.camera.height}, "
                 f"depth {float(ov.depth.min()):.2f}-{float(ov.depth.max()):.2f} m ({describe_depth_colours(colour_map)})")
    click.echo(text)
