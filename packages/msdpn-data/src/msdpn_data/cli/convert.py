"""``msdpn-data convert DATASET SOURCE --out PATH [options]``: one subcommand per dataset.

Each subcommand turns its options into the dataset converter's jobs
(:mod:`msdpn_data.converters`); :func:`write_jobs` writes them and prints the summary: per
sequence the frames written and skipped and the scans' quality, and the frames flagged.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from msdpn_data.cli.options import (
    conversion_options,
    item_list,
    parse_groups,
    slice_options,
    split_option,
    topic_options,
)
from msdpn_data.cli.resume import resume_command

if TYPE_CHECKING:
    from msdpn_data.converters.jobs import SequenceJob


@click.group("convert")
def command() -> None:
    """Convert a dataset from its own layout into an msdpn store (resumable: re-run to continue)."""


def write_jobs(ctx: click.Context, *, out: Path, backend: str | None, batch_frames: int,
               progress: bool | None, workers: int, min_valid_beams: int, dataset: str,
               depth_units: str, depth_range: tuple[float, float], options: dict[str, Any],
               jobs: Sequence[SequenceJob], notes: Sequence[str] = ()) -> None:
    """Write ``jobs`` into the store at ``out`` and print the summary."""
    from msdpn_data.converters.executor import run_conversion
    from msdpn_data.store import StoreWriter
    from msdpn_data.store.info import store_info

    with StoreWriter.open(
        out, dataset=dataset, depth_units=depth_units, depth_range=depth_range,
        command=resume_command(ctx), options=options, backend=backend, batch_frames=batch_frames,
        min_valid_beams=min_valid_beams,
    ) as writer:
        summary = run_conversion(writer, jobs, progress=progress, workers=workers)
    summary.notes.extend(notes)
    summary.store = store_info(out)
    click.echo(f"{out}: {dataset} store complete")
    click.echo(summary.format())


@command.command("kitti")
@click.argument("source", type=click.Path(path_type=Path))
@conversion_options
@click.option("--layout", type=click.Choice(["auto", "odometry", "raw"]), default="auto", show_default=True,
              help="Source layout; auto finds dataset/sequences (odometry) or DATE/calib_cam_to_cam.txt (raw).")
@click.option("--sequences", default=None, metavar="LIST",
              help="Sequences (odometry: 00-10,13) or drives (raw: 2011_09_26_drive_0001) to convert; default all.")
@split_option
@slice_options
@click.pass_context
def kitti_command(ctx: click.Context, source: Path, out: Path, backend: str | None, batch_frames: int,
                  progress: bool | None, workers: int, min_valid_beams: int, layout: str,
                  sequences: str | None, split: tuple[str, ...], slice_elevation: float,
                  slice_height: float | None, scan_resolution: float, scan_fov: float) -> None:
    """KITTI odometry (dataset/sequences/NN) or raw (DATE/DATE_drive_NNNN_sync) into a store."""
    from msdpn_data.converters.kitti import DEPTH_RANGE, KittiOptions, kitti_jobs
    from msdpn_data.converters.velodyne import SliceConfig

    opts = KittiOptions(
        layout=layout, sequences=item_list(sequences, "--sequences"),
        split=parse_groups(split, "--split") or None,
        slice=SliceConfig(elevation_deg=slice_elevation, height=slice_height, resolution_deg=scan_resolution,
                          fov_deg=scan_fov),
    )
    found, jobs = kitti_jobs(source, opts)
    write_jobs(ctx, out=out, backend=backend, batch_frames=batch_frames, progress=progress,
               workers=workers, min_valid_beams=min_valid_beams,
               dataset=f"kitti-{found}", depth_units="m", depth_range=DEPTH_RANGE,
               options=opts.as_options(found), jobs=jobs)


@command.command("kitti-dc")
@click.argument("source", type=click.Path(path_type=Path))
@conversion_options
@click.option("--splits", default=None, metavar="LIST",
              help="The benchmark's splits to convert (train,val,val_selection_cropped); default every one found.")
@click.option("--raw", type=click.Path(path_type=Path), default=None, metavar="DIR",
              help="Folder of the raw drives (DATE/calib_*.txt, DATE/DATE_drive_NNNN_sync/); default SOURCE.")
@click.option("--sequences", default=None, metavar="LIST",
              help="Sequences to convert, by store name (2011_09_26_drive_0001); default all.")
@slice_options
@click.pass_context
def kitti_dc_command(ctx: click.Context, source: Path, out: Path, backend: str | None, batch_frames: int,
                     progress: bool | None, workers: int, min_valid_beams: int, splits: str | None,
                     raw: Path | None, sequences: str | None, slice_elevation: float, slice_height: float | None,
                     scan_resolution: float, scan_fov: float) -> None:
    """KITTI depth completion (data_depth_annotated + data_depth_velodyne, depth_selection) into a store."""
    from msdpn_data.converters.kitti_dc import DEPTH_RANGE, KittiDcOptions, kitti_dc_jobs
    from msdpn_data.converters.velodyne import SliceConfig

    opts = KittiDcOptions(
        splits=item_list(splits, "--splits"), raw=raw, sequences=item_list(sequences, "--sequences"),
        slice=SliceConfig(elevation_deg=slice_elevation, height=slice_height, resolution_deg=scan_resolution,
                          fov_deg=scan_fov),
    )
    found, jobs = kitti_dc_jobs(source, opts)
    write_jobs(ctx, out=out, backend=backend, batch_frames=batch_frames, progress=progress,
               workers=workers, min_valid_beams=min_valid_beams, dataset="kitti-dc", depth_units="m",
               depth_range=DEPTH_RANGE, options=opts.as_options(found), jobs=jobs)


@command.command("nclt")
@click.argument("source", type=click.Path(path_type=Path))
@conversion_options
@click.option("--dates", default=None, metavar="LIST",
              help="Dates to convert, e.g. 2012-01-08,2012-01-15; default the paper's seven that are present.")
@split_option
@click.option("--calib", "calib_dir", type=click.Path(path_type=Path), default=None,
              help="Folder with K_camN.csv, x_lb3_cN.csv (and the U2D map); default SOURCE/cam_params.")
@click.option("--camera", type=click.IntRange(0, 5), default=5, show_default=True, help="Ladybug3 camera.")
@click.option("--laser", type=click.Choice(["30m", "4m"]), default="30m", show_default=True,
              help="Which Hokuyo is the 2D laser: UTM-30LX (hokuyo_30m.bin) or URG-04LX (hokuyo_4m.bin).")
@click.option("--tolerance-ms", type=click.FloatRange(min=0.0), default=12.5, show_default=True,
              help="Largest image-to-scan time difference; frames without a scan that close are skipped.")
@click.option("--gt-tolerance-ms", type=click.FloatRange(min=0.0), default=50.0, show_default=True,
              help="Largest image-to-velodyne_sync time difference.")
@click.option("--velodyne-frame", type=click.Choice(["body", "velodyne"]), default="body", show_default=True,
              help="Frame of the velodyne_sync points (see docs/datasets/nclt.md).")
@click.pass_context
def nclt_command(ctx: click.Context, source: Path, out: Path, backend: str | None, batch_frames: int,
                 progress: bool | None, workers: int, min_valid_beams: int, dates: str | None,
                 split: tuple[str, ...], calib_dir: Path | None, camera: int, laser: str,
                 tolerance_ms: float, gt_tolerance_ms: float, velodyne_frame: str) -> None:
    """NCLT (Ladybug3 + Hokuyo + velodyne_sync, by date) into a store."""
    from msdpn_data.converters.nclt import DEPTH_RANGE, NcltOptions, nclt_jobs

    opts = NcltOptions(
        dates=tuple(d.strip() for d in dates.split(",") if d.strip()) if dates else (),
        split=parse_groups(split, "--split") or None, camera=camera, laser=laser,
        tolerance=tolerance_ms / 1e3, gt_tolerance=gt_tolerance_ms / 1e3,
        velodyne_frame=velodyne_frame, calib_dir=calib_dir,
    )
    jobs, notes = nclt_jobs(source, opts)
    write_jobs(ctx, out=out, backend=backend, batch_frames=batch_frames, progress=progress,
               workers=workers, min_valid_beams=min_valid_beams,
               dataset="nclt", depth_units="m", depth_range=DEPTH_RANGE,
               options=opts.as_options(), jobs=jobs, notes=notes)


@command.command("rosbag")
@click.argument("bags", nargs=-1, required=True, type=click.Path(path_type=Path))
@conversion_options
@click.option("--preset", type=click.Choice(["realsense-hokuyo", "kaist"]), default=None,
              help="Topic names of a known rig (RealSense colour + aligned depth, Hokuyo /scan); flags override.")
@topic_options()
@click.option("--depth-topic", default=None,
              help="Depth Image (16UC1 mm or 32FC1 m) aligned to the colour image, the ground truth; X finds "
                   "X/compressedDepth where only that is there.")
@click.option("--rig", type=click.Path(path_type=Path), default=None,
              help="msdpn rig file: intrinsics, extrinsics and gravity instead of CameraInfo and /tf_static.")
@click.option("--camera-frame", default=None, help="Camera optical frame in /tf_static (default: the image's frame_id).")
@click.option("--laser-frame", default=None, help="Laser frame in /tf_static (default: the scan's frame_id).")
@click.option("--base-frame", default="base_link", show_default=True,
              help="Frame whose -z is gravity (when in /tf_static).")
@click.option("--tolerance-ms", type=click.FloatRange(min=0.0), default=12.5, show_default=True,
              help="Largest image-to-scan time difference; frames without a scan that close are skipped "
                   "(the summary says the tolerance that would pair them).")
@click.option("--depth-tolerance-ms", type=click.FloatRange(min=0.0), default=None,
              help="Largest image-to-depth time difference (default: --tolerance-ms's).")
@click.option("--clock", type=click.Choice(["header", "bag"]), default="header", show_default=True,
              help="Match on header stamps, or on the times the bag recorded the messages.")
@click.option("--split", "split", default="train", show_default=True, help="Split of every frame.")
@click.option("--depth-min", type=float, default=0.1, show_default=True, help="Valid ground truth from (m).")
@click.option("--depth-max", type=float, default=10.0, show_default=True, help="Valid ground truth up to (m).")
@click.option("--dataset", "dataset_name", default="rosbag", show_default=True, help="Dataset name in the store.")
@click.option("--strict", is_flag=True,
              help="Refuse an MCAP cut off mid-write instead of converting its complete messages.")
@click.pass_context
def rosbag_command(ctx: click.Context, bags: tuple[Path, ...], out: Path, backend: str | None, batch_frames: int,
                   progress: bool | None, workers: int, min_valid_beams: int, preset: str | None,
                   image_topic: str | None, depth_topic: str | None, scan_topic: str | None,
                   camera_info_topic: str | None, rig: Path | None, camera_frame: str | None,
                   laser_frame: str | None, base_frame: str, tolerance_ms: float,
                   depth_tolerance_ms: float | None, clock: str, split: str, depth_min: float,
                   depth_max: float, dataset_name: str, strict: bool) -> None:
    """ROS 1 .bag files, ROS 2 bag folders (sqlite3, mcap) or bare .mcap files into a store: one sequence per bag."""
    from contextlib import ExitStack

    from msdpn_data.converters.rosbag import rosbag_jobs
    from msdpn_data.ros.bag import RosbagOptions

    opts = RosbagOptions(
        image_topic=image_topic, depth_topic=depth_topic, scan_topic=scan_topic,
        camera_info_topic=camera_info_topic, rig=rig.resolve() if rig else None, camera_frame=camera_frame,
        laser_frame=laser_frame, base_frame=base_frame, tolerance=tolerance_ms / 1e3,
        depth_tolerance=None if depth_tolerance_ms is None else depth_tolerance_ms / 1e3, clock=clock,
        split=split, depth_range=(depth_min, depth_max),
    ).with_preset(preset)
    with ExitStack() as stack:
        jobs, notes = rosbag_jobs(list(bags), opts, stack, strict=strict)
        write_jobs(ctx, out=out, backend=backend, batch_frames=batch_frames, progress=progress,
                   workers=workers, min_valid_beams=min_valid_beams,
                   dataset=dataset_name, depth_units="mm", depth_range=opts.depth_range,
                   options=opts.as_options(), jobs=jobs, notes=notes)


@command.command("kaist")
@click.argument("source", type=click.Path(path_type=Path))
@conversion_options
@click.option("--scenes", default=None, metavar="LIST", help="Scenes to convert (comma separated); default all.")
@split_option
@click.option("--tolerance-ms", type=click.FloatRange(min=0.0), default=12.5, show_default=True,
              help="Largest image-to-scan time difference; frames without a scan that close are skipped.")
@click.pass_context
def kaist_command(ctx: click.Context, source: Path, out: Path, backend: str | None, batch_frames: int,
                  progress: bool | None, workers: int, min_valid_beams: int, scenes: str | None,
                  split: tuple[str, ...], tolerance_ms: float) -> None:
    """KAIST RGBD-scan in msdpn's folder layout (docs/datasets/kaist.md) into a store."""
    from msdpn_data.converters.kaist import DEPTH_RANGE, KaistOptions, kaist_jobs

    opts = KaistOptions(scenes=tuple(s.strip() for s in scenes.split(",") if s.strip()) if scenes else (),
                        split=parse_groups(split, "--split") or None, tolerance=tolerance_ms / 1e3)
    jobs, notes = kaist_jobs(source, opts)
    write_jobs(ctx, out=out, backend=backend, batch_frames=batch_frames, progress=progress,
               workers=workers, min_valid_beams=min_valid_beams,
               dataset="kaist", depth_units="mm", depth_range=DEPTH_RANGE,
               options=opts.as_options(), jobs=jobs, notes=notes)
