"""KITTI depth completion (both of the benchmark's layouts) into the store.

Per frame: camera 2's (or 3's) rectified image, the benchmark's annotated depth as the ground truth,
the benchmark's projected scan (``velodyne_raw``) as the multi-line LiDAR's depth image (the
store's ``lidar_depth``) with each pixel's true ring where the raw drive's scan is present, and the
paper's input, a 2D scan:

- where the raw drive's ``velodyne_points/data/*.bin`` is present, the true ring nearest the slice
  plane, as the KITTI converter cuts it (:mod:`~msdpn_data.converters.velodyne`);
- where only ``velodyne_raw`` exists, its pixels back-projected and binned by pitch
  (:func:`~msdpn_data.converters.velodyne_raw.pitch_slice`).

Each sequence's ``lidar`` attribute records which (``slice``: ``rings`` or ``pitch-bins``), and
whether its rings are known. See docs/datasets/kitti-dc.md for the layouts and every choice.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from contextlib import ExitStack
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np
from msdpn_core.calibration.kitti import read_kitti_raw_calibration
from msdpn_core.camera import PinholeCamera, size_text
from msdpn_core.errors import CalibrationError
from msdpn_core.transform import RigidTransform

from msdpn_data.converters.jobs import FrameJob, SequenceJob, SourceFrame
from msdpn_data.converters.kitti import DEPTH_RANGE, read_raw_times
from msdpn_data.converters.velodyne import (
    SliceConfig,
    estimate_ring_height,
    find_rings,
    finite_points,
    read_kitti_velodyne,
    simulate_scan,
)
from msdpn_data.converters.velodyne_raw import pitch_slice, projected_rings, ring_image
from msdpn_data.files import (
    MissingSourceError,
    SourceFormatError,
    image_size,
    read_color_image,
    read_kitti_depth_png,
    require_dir,
    require_file,
)

__all__ = ["DEPTH_RANGE", "KITTI_DC_SPLITS", "KittiDcOptions", "kitti_dc_jobs"]

#: The benchmark's splits with ground truth, in the store's order.
KITTI_DC_SPLITS = ("train", "val", "val_selection_cropped")
#: The HDL-64E's lasers.
LASERS = 64
#: The train/val drives' camera (the benchmark has image_03 too; the store keeps camera 2, as the
#: KITTI converter does).
CAMERA_INDEX = 2
#: ``val_selection_cropped``'s file names: DRIVE_sync_KIND_FRAME_image_0C.png (or .txt).
_CROPPED = re.compile(r"^(?P<drive>\d{4}_\d\d_\d\d_drive_\d{4})_sync_image_(?P<frame>\d{10})_image_0(?P<cam>[23])\.png$")
#: The laser frame of a sequence with neither a raw scan nor the Velodyne's calibration: the
#: camera's, its axes turned to x forward, y left, z up (this maps it into the camera frame).
_CAMERA_AS_LASER = RigidTransform(np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]), np.zeros(3))
FRAME_RATE_HZ = 10.0


@dataclass(frozen=True)
class KittiDcOptions:
    """Options of a KITTI depth completion conversion (they become the store's ``options``).

    Attributes:
        splits: the benchmark's splits to convert (:data:`KITTI_DC_SPLITS`); empty: all found.
        raw: the folder of the raw drives (``DATE/calib_*.txt``, ``DATE/DATE_drive_NNNN_sync/``);
            ``None``: the source folder.
        sequences: only these sequences (store names); empty: all.
        slice: how the 2D scan is cut.
    """

    splits: tuple[str, ...] = ()
    raw: Path | None = None
    sequences: tuple[str, ...] = ()
    slice: SliceConfig = SliceConfig()

    def as_options(self, splits: tuple[str, ...]) -> dict[str, object]:
        return {"splits": list(splits), "raw": None if self.raw is None else str(self.raw),
                "sequences": list(self.sequences), "lidar_lasers": LASERS, **self.slice.as_options()}


@dataclass(frozen=True)
class _Files:
    """One frame's files: image, annotated depth, ``velodyne_raw`` and the raw scan (if any)."""

    key: str
    image: Path
    gt: Path
    lidar: Path
    scan: Path | None


@dataclass
class _Sequence:
    """One sequence to convert: a drive's frames of one split and camera."""

    name: str
    split: str
    drive: Path | None  # the raw drive folder, where found
    camera: PinholeCamera
    velo_to_camera: RigidTransform | None
    frames: list[_Files]
    provenance: dict[str, object] = field(default_factory=dict)


def kitti_dc_jobs(source: Path, options: KittiDcOptions,
                  known: Mapping[str, float] | None = None) -> tuple[tuple[str, ...], list[SequenceJob]]:
    """The splits found (or asked for) and their sequence jobs; ``known`` maps a sequence to the
    slice height estimated for it before (a worker rebuilding a job)."""
    source = require_dir(Path(source).resolve(), "KITTI depth completion source")
    raw = require_dir(options.raw.resolve(), "raw KITTI drives") if options.raw is not None else source
    found = tuple(s for s in KITTI_DC_SPLITS if _split_dir(source, s).is_dir())
    splits = options.splits or found
    unknown = sorted(set(splits) - set(KITTI_DC_SPLITS))
    if unknown:
        raise MissingSourceError(unknown[0], f"not a split of the benchmark ({', '.join(KITTI_DC_SPLITS)})")
    if not splits:
        raise MissingSourceError(source, "no KITTI depth completion layout: expected data_depth_annotated/"
                                 "{train,val}/ or depth_selection/val_selection_cropped/")
    sequences = []
    for split in splits:
        directory = require_dir(_split_dir(source, split), f"{split} split")
        sequences += _cropped(directory, raw) if split == "val_selection_cropped" else _drives(source, split, raw)
    if options.sequences:
        missing = sorted(set(options.sequences) - {s.name for s in sequences})
        if missing:
            raise MissingSourceError(missing[0], "no such sequence in the benchmark's folders")
        sequences = [s for s in sequences if s.name in options.sequences]
    jobs = [_job(s, options.slice, (known or {}).get(s.name)) for s in sequences]
    return splits, [replace(job, reopen=partial(_reopen, source, options, job.name,
                                                float(job.provenance["slice_height_m"])))  # type: ignore[arg-type]
                    for job in jobs]


def _reopen(source: Path, options: KittiDcOptions, name: str, height: float, _stack: ExitStack) -> SequenceJob:
    """The job of sequence ``name`` alone, built again (in a conversion worker)."""
    return kitti_dc_jobs(source, replace(options, sequences=(name,)), {name: height})[1][0]


def _split_dir(source: Path, split: str) -> Path:
    if split == "val_selection_cropped":
        return source / "depth_selection" / "val_selection_cropped"
    return source / "data_depth_annotated" / split


def _raw_drive(raw: Path, drive: str) -> Path:
    """``raw/DATE/DRIVE_sync``, for ``drive`` ``DATE_drive_NNNN_sync``."""
    return raw / drive[:10] / drive


def _calibration(raw: Path, drive: str, camera: int, size: tuple[int, int],
                 required: bool) -> tuple[PinholeCamera | None, RigidTransform | None, list[str] | None]:
    """The date's calibration of ``drive``: camera ``camera`` at ``size`` ``(H, W)`` and
    Velodyne -> that rectified camera; ``None`` s where the files are absent and not ``required``."""
    date = raw / drive[:10]
    cc, vc = date / "calib_cam_to_cam.txt", date / "calib_velo_to_cam.txt"
    if not required and not (cc.is_file() and vc.is_file()):
        return None, None, None
    calib = read_kitti_raw_calibration(require_file(cc, "raw calibration calib_cam_to_cam.txt"),
                                       require_file(vc, "raw calibration calib_velo_to_cam.txt"))
    return calib.camera(camera, size[1], size[0]), calib.velo_to_camera(camera), [str(cc), str(vc)]


def _drives(source: Path, split: str, raw: Path) -> list[_Sequence]:
    """The ``train`` or ``val`` drives: ``data_depth_annotated/SPLIT/DRIVE_sync`` with their
    ``data_depth_velodyne`` pair, the raw drive's ``image_02`` and the date's calibration."""
    gt_root = source / "data_depth_annotated" / split
    out = []
    for gt_drive in sorted(p for p in gt_root.glob("*_sync") if p.is_dir()):
        drive = gt_drive.name
        gt_dir = require_dir(gt_drive / "proj_depth" / "groundtruth" / "image_02", "annotated depth")
        lidar_dir = require_dir(source / "data_depth_velodyne" / split / drive / "proj_depth" / "velodyne_raw" / "image_02",
                                "velodyne_raw")
        raw_drive = require_dir(_raw_drive(raw, drive), f"raw drive {drive} (its image_02; --raw names the "
                                "folder of the raw dates)")
        image_dir = require_dir(raw_drive / "image_02" / "data", "raw image_02/data")
        scan_dir = raw_drive / "velodyne_points" / "data"
        frames = []
        for gt in sorted(gt_dir.glob("*.png")):
            lidar, image = lidar_dir / gt.name, image_dir / gt.name
            require_file(lidar, f"velodyne_raw PNG of the annotated frame {gt}")
            require_file(image, f"image of the annotated frame {gt}")
            frames.append(_Files(gt.stem, image, gt, lidar, scan_dir / f"{gt.stem}.bin" if scan_dir.is_dir() else None))
        if not frames:
            raise MissingSourceError(gt_dir, "no annotated depth PNGs")
        camera, velo, calibration = _calibration(raw, drive, CAMERA_INDEX, image_size(frames[0].image), True)
        out.append(_Sequence(drive.removesuffix("_sync"), split, raw_drive, camera, velo, frames,  # type: ignore[arg-type]
                             {"sources": [str(gt_drive), str(lidar_dir), str(raw_drive)], "calibration": calibration}))
    if not out:
        raise MissingSourceError(gt_root, "no DATE_drive_NNNN_sync folders of annotated depth")
    return out


def _cropped(directory: Path, raw: Path) -> list[_Sequence]:
    """``val_selection_cropped``: one sequence per drive and camera, its intrinsics from the
    frames' ``intrinsics/*.txt`` (one ``K`` per sequence), the Velodyne's calibration and raw
    scans where ``raw`` holds the drive."""
    folders = {name: require_dir(directory / name, f"val_selection_cropped/{name}")
               for name in ("image", "groundtruth_depth", "velodyne_raw", "intrinsics")}
    groups: dict[tuple[str, str], list[tuple[_Files, Path]]] = {}
    for image in sorted(folders["image"].glob("*.png")):
        m = _CROPPED.match(image.name)
        if m is None:
            raise SourceFormatError(image, "not named DATE_drive_NNNN_sync_image_FRAME_image_0C.png")
        drive, frame, cam = m["drive"] + "_sync", m["frame"], m["cam"]
        gt = folders["groundtruth_depth"] / f"{drive}_groundtruth_depth_{frame}_image_0{cam}.png"
        lidar = folders["velodyne_raw"] / f"{drive}_velodyne_raw_{frame}_image_0{cam}.png"
        k = folders["intrinsics"] / f"{image.stem}.txt"
        for path, what in ((gt, "groundtruth_depth"), (lidar, "velodyne_raw"), (k, "intrinsics")):
            require_file(path, f"{what} of the cropped image {image.name}")
        scan = _raw_drive(raw, drive) / "velodyne_points" / "data" / f"{frame}.bin"
        groups.setdefault((drive, cam), []).append((_Files(frame, image, gt, lidar, scan if scan.is_file() else None), k))
    if not groups:
        raise MissingSourceError(folders["image"], "no cropped images")
    out = []
    for (drive, cam), items in groups.items():
        size = image_size(items[0][0].image)
        matrices = [_read_intrinsics(k) for _, k in items]
        for (_, k), matrix in zip(items, matrices, strict=True):
            if not np.allclose(matrix, matrices[0], rtol=0, atol=1e-6):
                raise CalibrationError(k, f"intrinsics differ from those of {items[0][1].name}, the same drive and camera")
        camera = PinholeCamera.from_matrix(matrices[0], size[1], size[0])
        _, velo, calibration = _calibration(raw, drive, int(cam), size, False)
        raw_drive = _raw_drive(raw, drive)
        out.append(_Sequence(f"{drive.removesuffix('_sync')}_image_0{cam}_cropped", "val_selection_cropped",
                             raw_drive if raw_drive.is_dir() else None, camera, velo, [f for f, _ in items],
                             {"sources": [str(directory)], "calibration": calibration}))
    return out


def _read_intrinsics(path: Path) -> np.ndarray:
    """A cropped frame's ``intrinsics/*.txt``: the 9 numbers of ``K``, row by row."""
    try:
        values = np.array(path.read_text().split(), np.float64)
    except ValueError:
        raise SourceFormatError(path, "expected the 9 numbers of a 3x3 K") from None
    if values.size != 9:
        raise SourceFormatError(path, f"expected the 9 numbers of a 3x3 K, got {values.size}")
    return values.reshape(3, 3)


def _times(seq: _Sequence) -> tuple[np.ndarray, str]:
    """Each frame's time: the raw drive's ``image_02/timestamps.txt`` line of its frame number
    where present, else the frame number at the Velodyne's 10 Hz."""
    numbers = np.array([int(f.key) for f in seq.frames])
    stamps = None if seq.drive is None else seq.drive / "image_02" / "timestamps.txt"
    if stamps is not None and stamps.is_file():
        return read_raw_times(stamps, int(numbers.max()) + 1)[numbers], str(stamps)
    return numbers / FRAME_RATE_HZ, "frame number / 10 Hz (no raw timestamps.txt)"


def _job(seq: _Sequence, config: SliceConfig, known_height: float | None) -> SequenceJob:
    """A sequence's job. With raw scans, the 2D scan is the true ring nearest the slice plane,
    the laser frame the Velodyne's raised to that laser's firing height (estimated once, from
    the first scan, as the KITTI converter does); without, the pitch bin of ``velodyne_raw``
    that holds the plane, in the LiDAR frame (the camera's turned, without calibration)."""
    rings = seq.velo_to_camera is not None and any(f.scan is not None for f in seq.frames)
    if rings:
        first = next(f.scan for f in seq.frames if f.scan is not None)
        height = config.height if config.height is not None else known_height
        if height is None:
            height = estimate_ring_height(read_kitti_velodyne(first), config, first)
        laser_to_camera = seq.velo_to_camera @ RigidTransform(np.eye(3), np.array([0.0, 0.0, height]))  # type: ignore[operator]
        laser = "simulated from the Velodyne ring nearest the slice plane (raw velodyne_points)"
    else:
        height = 0.0
        laser_to_camera = seq.velo_to_camera if seq.velo_to_camera is not None else _CAMERA_AS_LASER
        laser = ("the velodyne_raw pitch bin holding the slice plane, in the "
                 + ("Velodyne frame" if seq.velo_to_camera is not None
                    else "camera frame turned to x forward, z up (no Velodyne calibration found)"))
    times, timestamps = _times(seq)
    frames = []
    for files, t in zip(seq.frames, times, strict=True):
        if rings and files.scan is None:
            frames.append(FrameJob(files.key, float(t), skip_reason="no velodyne_points scan for the frame"))
        else:
            frames.append(FrameJob(files.key, float(t), _loader(files, seq, laser_to_camera, config, rings)))
    lidar = {"lasers": LASERS, "rings": rings, "slice": "rings" if rings else "pitch-bins",
             "lidar_to_camera": None if seq.velo_to_camera is None else seq.velo_to_camera.matrix.tolist(),
             "source": "data_depth_velodyne velodyne_raw (16-bit PNG, value / 256 m)"
                       + ("; rings from the raw velodyne_points, matched per pixel" if rings else "")}
    provenance = {"dataset": "kitti-dc", "split": seq.split, **seq.provenance,
                  "ground_truth": "KITTI depth completion annotated depth (16-bit PNG, value / 256 m)",
                  "laser": laser, "timestamps": timestamps, "slice_height_m": float(height)}
    return SequenceJob(name=seq.name, split=seq.split, camera=seq.camera, laser_to_camera=laser_to_camera,
                       frames=frames, provenance=provenance, lidar=lidar)


def _loader(files: _Files, seq: _Sequence, laser_to_camera: RigidTransform, config: SliceConfig,
            rings: bool) -> Callable[[], SourceFrame]:
    camera = seq.camera

    def load() -> SourceFrame:
        rgb = read_color_image(files.image)
        if rgb.shape[:2] != camera.size:
            raise CalibrationError(files.image, f"image is {size_text(rgb.shape[:2])}, the sequence's first "
                                   f"image and calibration are {size_text(camera.size)} (HxW)")
        gt = read_kitti_depth_png(files.gt, camera.size)
        lidar = read_kitti_depth_png(files.lidar, camera.size)
        if not rings:
            return SourceFrame(rgb, gt, pitch_slice(lidar, camera, laser_to_camera, config), lidar)
        cloud = finite_points(read_kitti_velodyne(files.scan), files.scan)  # type: ignore[arg-type]
        raw_depth, raw_ring = projected_rings(cloud, find_rings(cloud, config, files.scan), camera,
                                              seq.velo_to_camera)  # type: ignore[arg-type]
        scan = simulate_scan(cloud, config, height=config.height, source=files.scan)
        return SourceFrame(rgb, gt, scan, lidar, ring_image(lidar, raw_depth, raw_ring))

    return load
