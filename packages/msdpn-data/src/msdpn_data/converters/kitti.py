"""KITTI (odometry and raw layouts) into the store.

Per frame: the left colour image (camera 2), the ground truth (every Velodyne point projected
into camera 2, z-buffered, metres; as in Ma & Karaman's sparse-to-dense), and a 2D scan
simulated from the Velodyne (one ring, resampled; :mod:`msdpn_data.converters.velodyne`).

The virtual 2D laser frame is the Velodyne frame, so ``laser_to_camera`` is Velodyne -> rectified
camera 2: ``K2^-1 P2 · Tr`` (odometry) or ``K2^-1 P_rect_02 · R_rect_00 · [R | T]`` (raw).
See docs/datasets/kitti.md for the layouts and every choice.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Callable, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np
from msdpn_core.calibration.kitti import read_kitti_odometry_calibration, read_kitti_raw_calibration
from msdpn_core.camera import PinholeCamera, size_text
from msdpn_core.errors import CalibrationError
from msdpn_core.projection import depth_image, project_points
from msdpn_core.transform import RigidTransform

from msdpn_data.converters.jobs import FrameJob, SequenceJob, SourceFrame
from msdpn_data.converters.velodyne import (
    SliceConfig,
    estimate_ring_height,
    read_kitti_velodyne,
    simulate_scan,
)
from msdpn_data.files import (
    MissingSourceError,
    SourceFormatError,
    image_size,
    read_color_image,
    require_dir,
    require_file,
)

CAMERA_INDEX = 2
#: Valid ground truth, metres (the HDL-64E's rated range is 120 m).
DEPTH_RANGE = (0.1, 120.0)
#: Sparse-to-dense's split of the odometry benchmark: sequences with poses train, the rest test.
DEFAULT_ODOMETRY_SPLIT = {f"{i:02d}": ("train" if i <= 10 else "test") for i in range(22)}
RAW_DEFAULT_SPLIT = "train"


@dataclass(frozen=True)
class KittiOptions:
    """Options of a KITTI conversion (they become the store's ``options``)."""

    layout: str = "auto"
    sequences: tuple[str, ...] = ()
    split: dict[str, str] | None = None
    slice: SliceConfig = SliceConfig()

    def as_options(self, layout: str) -> dict[str, object]:
        return {
            "layout": layout, "sequences": list(self.sequences),
            "split": dict(sorted((self.split or {}).items())), "camera": CAMERA_INDEX,
            **self.slice.as_options(),
        }


def detect_layout(source: Path) -> tuple[str, Path]:
    """``("odometry", sequences_dir)`` or ``("raw", source)``, from what ``source`` holds."""
    source = require_dir(source, "KITTI source")
    for cand in (source, source / "sequences", source / "dataset" / "sequences"):
        if cand.name == "sequences" and cand.is_dir():
            return "odometry", cand
    if (source / "calib_cam_to_cam.txt").is_file() or any(source.glob("*/calib_cam_to_cam.txt")):
        return "raw", source
    raise MissingSourceError(
        source,
        "not a KITTI layout: expected dataset/sequences/NN/ (odometry) or "
        "DATE/calib_cam_to_cam.txt with DATE/DATE_drive_NNNN_sync/ (raw)",
    )


def project_cloud(points: np.ndarray, camera: PinholeCamera, velo_to_camera: RigidTransform) -> np.ndarray:
    """Ground-truth depth: ``(N, >=3)`` Velodyne points -> ``(H, W)`` float32 metres, z-buffered,
    0 where no point lands or the depth is outside :data:`DEPTH_RANGE`."""
    depth = depth_image(project_points(velo_to_camera.apply(points[:, :3]), camera), camera)
    depth[(depth < DEPTH_RANGE[0]) | (depth > DEPTH_RANGE[1])] = 0.0
    return depth


def _loader(image: Path, scan: Path, camera: PinholeCamera, velo_to_camera: RigidTransform,
            config: SliceConfig) -> Callable[[], SourceFrame]:
    def load() -> SourceFrame:
        rgb = read_color_image(image)
        if rgb.shape[:2] != camera.size:
            raise CalibrationError(
                image, f"image is {size_text(rgb.shape[:2])}, the sequence's first image and "
                f"calibration are {size_text(camera.size)} (HxW)",
            )
        cloud = read_kitti_velodyne(scan)
        depth = project_cloud(cloud, camera, velo_to_camera)
        return SourceFrame(rgb, depth, simulate_scan(cloud, config, height=config.height, source=scan))

    return load


def _sequence_job(name: str, split: str, camera: PinholeCamera, velo: RigidTransform,
                  images: Sequence[Path], scans: dict[str, Path], times: np.ndarray,
                  config: SliceConfig, provenance: dict[str, object], known: Mapping[str, float]) -> SequenceJob:
    """The job of one sequence. Every frame of the sequence shares one laser frame: the Velodyne
    frame raised to the height the sliced laser fires from (level, like the Velodyne), estimated
    once, from the first frame that has a scan, unless ``config.height`` fixes it or ``known``
    holds the estimate already (a worker rebuilding the job)."""
    height = config.height if config.height is not None else known.get(name)
    if height is None:
        first = next((scans[p.stem] for p in images if p.stem in scans), None)
        height = 0.0 if first is None else estimate_ring_height(read_kitti_velodyne(first), config, first)
    laser_to_velo = RigidTransform(np.eye(3), np.array([0.0, 0.0, height]))
    frames = []
    for img, t in zip(images, times, strict=True):
        scan = scans.get(img.stem)
        if scan is None:
            frames.append(FrameJob(img.stem, float(t), skip_reason="no Velodyne scan for the image"))
        else:
            frames.append(FrameJob(img.stem, float(t), _loader(img, scan, camera, velo, config)))
    return SequenceJob(name=name, split=split, camera=camera, laser_to_camera=velo @ laser_to_velo,
                       frames=frames, provenance={**provenance, "slice_height_m": height})


def _check_principal_point(camera: PinholeCamera, calib: Path, image: Path) -> None:
    """A calibration for another image size puts the principal point off the image."""
    if not (0 <= camera.cx < camera.width and 0 <= camera.cy < camera.height):
        raise CalibrationError(
            calib, f"principal point ({camera.cx:.1f}, {camera.cy:.1f}) lies outside the "
            f"{size_text(camera.size)} (HxW) image {image.name}: calibration and images do not match",
        )


def _split_of(name: str, split: dict[str, str] | None, default: str | None) -> str:
    if split:
        for pattern, value in split.items():
            if name == pattern or fnmatch.fnmatchcase(name, pattern):
                return value
        raise MissingSourceError(name, f"sequence has no split; add it to --split (given: {sorted(split)})")
    if default is not None:
        return default
    if name not in DEFAULT_ODOMETRY_SPLIT:
        raise MissingSourceError(name, "not an odometry sequence 00-21, so it has no default split; give --split")
    return DEFAULT_ODOMETRY_SPLIT[name]


def odometry_jobs(sequences_dir: Path, options: KittiOptions,
                  known: Mapping[str, float] | None = None) -> list[SequenceJob]:
    """One job per odometry sequence ``NN`` with both ``image_2/`` and ``velodyne/`` (``known``:
    as :func:`kitti_jobs`')."""
    names = sorted(p.name for p in sequences_dir.iterdir() if p.is_dir())
    if options.sequences:
        missing = sorted(set(options.sequences) - set(names))
        if missing:
            raise MissingSourceError(sequences_dir / missing[0], "sequence folder not found")
        names = [n for n in names if n in options.sequences]
    else:
        names = [n for n in names if (sequences_dir / n / "image_2").is_dir()]
    if not names:
        raise MissingSourceError(sequences_dir, "no sequence with an image_2/ folder")
    jobs = []
    for name in names:
        seq = sequences_dir / name
        image_dir = require_dir(seq / "image_2", "left colour image (image_2)")
        velo_dir = require_dir(seq / "velodyne", "Velodyne (velodyne)")
        calib_path = require_file(seq / "calib.txt", "calibration calib.txt")
        times_path = require_file(seq / "times.txt", "timestamps times.txt")
        images = sorted(image_dir.glob("*.png"))
        if not images:
            raise MissingSourceError(image_dir, "no .png images")
        times = _read_times(times_path, len(images))
        calib = read_kitti_odometry_calibration(calib_path)
        camera = _camera(calib, images[0])
        _check_principal_point(camera, calib_path, images[0])
        velo = calib.velo_to_camera(CAMERA_INDEX)
        scans = {p.stem: p for p in velo_dir.glob("*.bin")}
        jobs.append(_sequence_job(
            name, _split_of(name, options.split, None), camera, velo, images, scans, times, options.slice,
            {"dataset": "kitti-odometry", "sources": [str(seq)], "calibration": str(calib_path),
             "ground_truth": "Velodyne HDL-64E projected into camera 2, z-buffered",
             "laser": "simulated from the Velodyne ring nearest the slice plane"}, known or {},
        ))
    return jobs


def _camera(calib: object, first_image: Path) -> PinholeCamera:
    h, w = image_size(first_image)  # every frame's image is checked against it as it is read
    return calib.camera(CAMERA_INDEX, w, h)  # type: ignore[attr-defined]


def _read_times(path: Path, count: int) -> np.ndarray:
    """``times.txt``: one float (seconds) per frame."""
    try:
        times = np.loadtxt(path, dtype=np.float64, ndmin=1)
    except ValueError as exc:
        raise SourceFormatError(path, f"expected one number (seconds) per line: {exc}") from None
    if times.ndim != 1 or times.size < count:
        raise SourceFormatError(path, f"has {times.size} timestamps for {count} images")
    return times[:count]


def read_raw_times(path: Path, count: int) -> np.ndarray:
    """Raw ``timestamps.txt``: ``YYYY-MM-DD HH:MM:SS.fffffffff`` per line -> seconds (UTC)."""
    lines = [s.strip() for s in path.read_text().splitlines() if s.strip()]
    try:
        stamps = np.array(lines, dtype="datetime64[ns]")
    except ValueError as exc:
        raise SourceFormatError(path, f"expected 'YYYY-MM-DD HH:MM:SS.fffffffff' lines: {exc}") from None
    if stamps.size < count:
        raise SourceFormatError(path, f"has {stamps.size} timestamps for {count} images")
    return stamps[:count].astype(np.int64) / 1e9


def raw_jobs(source: Path, options: KittiOptions, known: Mapping[str, float] | None = None) -> list[SequenceJob]:
    """One job per ``DATE/DATE_drive_NNNN_sync`` drive under ``source`` (a date folder or its
    parent; ``known``: as :func:`kitti_jobs`')."""
    date_dirs = [source] if (source / "calib_cam_to_cam.txt").is_file() else sorted(
        p.parent for p in source.glob("*/calib_cam_to_cam.txt")
    )
    drives = [(d, p) for d in date_dirs for p in sorted(d.glob("*_drive_*_sync")) if p.is_dir()]
    if options.sequences:
        drives = [(d, p) for d, p in drives if _drive_name(p) in options.sequences]
        found = {_drive_name(p) for _, p in drives}
        missing = sorted(set(options.sequences) - found)
        if missing:
            raise MissingSourceError(source / missing[0], "drive folder (DATE_drive_NNNN_sync) not found")
    if not drives:
        raise MissingSourceError(source, "no DATE_drive_NNNN_sync folder beside calib_cam_to_cam.txt")
    jobs = []
    for date_dir, drive in drives:
        name = _drive_name(drive)
        cc = require_file(date_dir / "calib_cam_to_cam.txt", "calib_cam_to_cam.txt")
        vc = require_file(date_dir / "calib_velo_to_cam.txt", "calib_velo_to_cam.txt")
        image_dir = require_dir(drive / "image_02" / "data", "left colour image (image_02/data)")
        velo_dir = require_dir(drive / "velodyne_points" / "data", "Velodyne (velodyne_points/data)")
        images = sorted(image_dir.glob("*.png"))
        if not images:
            raise MissingSourceError(image_dir, "no .png images")
        times = read_raw_times(require_file(drive / "image_02" / "timestamps.txt", "image_02/timestamps.txt"),
                                len(images))
        calib = read_kitti_raw_calibration(cc, vc)
        camera = _camera(calib, images[0])
        size = calib.image_sizes.get(f"S_rect_0{CAMERA_INDEX}")
        if size is not None and size != (camera.width, camera.height):
            raise CalibrationError(
                cc, f"rectified size {size_text((size[1], size[0]))} does not match the image "
                f"{images[0].name} ({size_text(camera.size)}, HxW)", key=f"S_rect_0{CAMERA_INDEX}",
            )
        _check_principal_point(camera, cc, images[0])
        velo = calib.velo_to_camera(CAMERA_INDEX)
        scans = {p.stem: p for p in velo_dir.glob("*.bin")}
        jobs.append(_sequence_job(
            name, _split_of(name, options.split, RAW_DEFAULT_SPLIT), camera, velo, images, scans, times,
            options.slice,
            {"dataset": "kitti-raw", "sources": [str(drive)], "calibration": [str(cc), str(vc)],
             "ground_truth": "Velodyne HDL-64E projected into camera 2, z-buffered; "
                             "scans are not motion-compensated",
             "laser": "simulated from the Velodyne ring nearest the slice plane"}, known or {},
        ))
    return jobs


def _drive_name(drive: Path) -> str:
    """``2011_09_26_drive_0001_sync`` -> ``2011_09_26_drive_0001``."""
    return drive.name.removesuffix("_sync")


def kitti_jobs(source: Path, options: KittiOptions,
               known: Mapping[str, float] | None = None) -> tuple[str, list[SequenceJob]]:
    """The layout found (or forced by ``options.layout``) and its sequence jobs; ``known`` maps
    a sequence to the slice height estimated for it before (not estimated again)."""
    source = Path(source).resolve()  # provenance must not depend on the working directory
    if options.layout == "auto":
        layout, root = detect_layout(source)
    elif options.layout == "odometry":
        layout, root = "odometry", next(
            (c for c in (source, source / "sequences", source / "dataset" / "sequences")
             if c.name == "sequences" and c.is_dir()),
            source,
        )
        require_dir(root, "KITTI odometry sequences")
    else:
        layout, root = "raw", require_dir(source, "KITTI raw source")
    jobs = odometry_jobs(root, options, known) if layout == "odometry" else raw_jobs(root, options, known)
    return layout, [replace(job, reopen=partial(_reopen, source, options, job.name,
                                                float(job.provenance["slice_height_m"])))  # type: ignore[arg-type]
                    for job in jobs]


def _reopen(source: Path, options: KittiOptions, name: str, height: float, _stack: ExitStack) -> SequenceJob:
    """The job of sequence (or drive) ``name`` alone, built again (in a conversion worker), its
    slice ``height`` as estimated when it was built first."""
    return kitti_jobs(source, replace(options, sequences=(name,)), {name: height})[1][0]
