"""``msdpn-data synth --out PATH [options]``: generate a synthetic store (resumable)."""

from __future__ import annotations

import time
from pathlib import Path

import click
from msdpn_core.camera import aspect_size, keeps_aspect, size_text

from msdpn_data.cli.options import height_by_width, progress_option
from msdpn_data.synthetic.generate import SynthConfig, SynthConfigError, write_synthetic
from msdpn_data.synthetic.rig import NATIVE_CAMERA

_D = SynthConfig()


def stored_size(size: tuple[int, int], stretch: bool) -> tuple[int, int]:
    """``--size`` as the ``(H, W)`` to store: the synthetic camera's images keep its aspect ratio
    unless ``stretch`` (fx and fy would scale apart). A size that keeps it only when read as
    ``WxH``, the order this option had before, is read so, with a deprecation warning."""
    native = NATIVE_CAMERA.size
    if stretch or keeps_aspect(native, size):
        return size
    swapped = (size[1], size[0])
    if keeps_aspect(native, swapped):
        click.echo(f"warning: --size {size_text(size)} read as WxH, this option's old order, so as "
                   f"{size_text(swapped)}; sizes are HxW now: write --size {size_text(swapped)} (WxH will "
                   "be refused in a later release)", err=True)
        return swapped
    sx, sy = size[1] / native[1], size[0] / native[0]
    raise click.BadParameter(
        f"{size_text(size)} (HxW) would stretch the {size_text(native)} synthetic camera's images "
        f"(x scaled by {sx:.3g}, y by {sy:.3g}: fx and fy apart); give a size of its aspect, such as "
        f"{size_text(aspect_size(native, size[1]))}, or --stretch to store them stretched", param_hint="--size")


@click.command("synth")
@click.option("--out", required=True, type=click.Path(path_type=Path),
              help="The store to write: *.h5 (HDF5) or *.zarr.")
@click.option("--frames", type=click.IntRange(min=0), default=_D.frames, show_default=True, help="Train frames.")
@click.option("--test-frames", type=click.IntRange(min=0), default=_D.test_frames, show_default=True,
              help="Test frames (from scenes no train frame sees).")
@click.option("--seed", type=click.IntRange(min=0), default=_D.seed, show_default=True,
              help="Master seed; the same seed gives byte-identical frames.")
@click.option("--family", type=click.Choice(["indoor", "street"]), default=_D.family, show_default=True,
              help="Scene family.")
@click.option("--size", "size", default=size_text((_D.height, _D.width)), show_default=True,
              callback=height_by_width, metavar="HxW",
              help=f"Stored image size, height first (the {size_text(NATIVE_CAMERA.size)} camera, resized).")
@click.option("--stretch", is_flag=True,
              help="Allow a --size of another aspect ratio than the camera's: the images are stretched "
                   "and fx, fy scale apart.")
@click.option("--laser-noise", type=click.FloatRange(min=0.0), default=_D.laser_noise, show_default=True,
              help="Laser range noise, 1 sigma, metres.")
@click.option("--depth-noise/--no-depth-noise", default=_D.depth_noise, show_default=True,
              help="Degrade the ground truth like a RealSense (noise and holes).")
@click.option("--sequences-per-scene", type=click.IntRange(min=1), default=_D.sequences_per_scene,
              show_default=True, help="Trajectories through each scene.")
@click.option("--min-length", type=click.IntRange(min=1), default=_D.min_length, show_default=True,
              help="Shortest sequence, frames.")
@click.option("--max-length", type=click.IntRange(min=1), default=_D.max_length, show_default=True,
              help="Longest sequence, frames.")
@click.option("--workers", type=click.IntRange(min=1), default=1, show_default=True,
              help="Rendering processes (the frames do not depend on it).")
@progress_option
def command(out: Path, frames: int, test_frames: int, seed: int, family: str, size: tuple[int, int],
                  stretch: bool, laser_noise: float, depth_noise: bool, sequences_per_scene: int, min_length: int,
                  max_length: int, workers: int, progress: bool | None) -> None:
    """Generate a synthetic camera + 2D LiDAR dataset into the store OUT.

    Re-running the same command resumes an interrupted run; a complete store is left as it is.
    """
    height, width = stored_size(size, stretch)
    try:
        config = SynthConfig(
            family=family, frames=frames, test_frames=test_frames, seed=seed, width=width, height=height,
            laser_noise=laser_noise, depth_noise=depth_noise, sequences_per_scene=sequences_per_scene,
            min_length=min_length, max_length=max_length,
        )
    except SynthConfigError as exc:
        raise click.UsageError(str(exc)) from None
    start = time.perf_counter()
    summary = write_synthetic(config, out, workers=workers, progress=progress)
    seconds = time.perf_counter() - start
    resumed = summary["frames"] - summary["written"]
    click.echo(f"{out}: {summary['frames']} frames ({summary['written']} generated in {seconds:.1f} s"
               + (f", {resumed} already there" if resumed else "") + ")")
