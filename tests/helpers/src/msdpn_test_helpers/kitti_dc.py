"""KITTI depth completion in the benchmark's exact layouts, written from the real raw frames.

The benchmark's PNGs are made here as the benchmark makes them: the Velodyne projected into
camera 2 (z-buffered), 16-bit, ``round(depth * 256)``, 0 = none. ``velodyne_raw`` is one sweep's
projection; the "annotated" ground truth is denser, the projection of that sweep and the next
one together (the benchmark accumulates 11, cleaned with stereo). ``val_selection_cropped``
is the benchmark's crop: the bottom 352 rows and the middle 1216 columns, ``K`` moved with it.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
from msdpn_core.calibration.kitti import read_kitti_raw_calibration
from msdpn_core.projection import depth_image, project_points
from msdpn_data.depth_encoding import encode_kitti_depth

from msdpn_test_helpers.sweeps import KITTI_DRIVE, lay_out_kitti_raw

#: The benchmark's crop of val_selection_cropped, ``(H, W)``.
CROP = (352, 1216)
#: The drives of the fixture: the real frames under two drive numbers, one per split.
TRAIN_DRIVE, VAL_DRIVE = KITTI_DRIVE, KITTI_DRIVE.replace("_0001_", "_0002_")
#: The annotated frames (the benchmark leaves out each drive's first and last frames too).
ANNOTATED = ("0000000001", "0000000002", "0000000003")


def projection(cloud: np.ndarray, date: Path) -> np.ndarray:
    """``(N, >=3)`` Velodyne points -> camera 2's ``(375, 1242)`` depth, metres, 0 = none."""
    calib = read_kitti_raw_calibration(date / "calib_cam_to_cam.txt", date / "calib_velo_to_cam.txt")
    camera = calib.camera(2, 1242, 375)
    return depth_image(project_points(calib.velo_to_camera(2).apply(cloud[:, :3]), camera), camera)


def crop(image: np.ndarray) -> np.ndarray:
    """The benchmark's crop of a full ``(375, 1242, ...)`` image."""
    top, left = image.shape[0] - CROP[0], (image.shape[1] - CROP[1]) // 2
    return image[top:top + CROP[0], left:left + CROP[1]]


def write_png(path: Path, depth: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), encode_kitti_depth(depth))


def write_kitti_dc(dest: Path, sample: Path) -> Path:
    """The benchmark's folders under ``dest`` from the real sample (``.../2011_09_26``): the raw
    drives under ``dest/raw`` (both drives the sample's five frames, with their scans), and
    ``data_depth_annotated``, ``data_depth_velodyne`` (train: drive 0001, val: drive 0002) and
    ``depth_selection/val_selection_cropped`` (drive 0002's annotated frames, camera 2) under
    ``dest``. Returns ``dest``."""
    frames = sample / "frames"
    images = sorted((frames / "image_02" / "data").glob("*.png"))
    scans = sorted((frames / "velodyne_points" / "data").glob("*.bin"))
    date = lay_out_kitti_raw(dest / "raw", sample, images, scans)
    shutil.copytree(date / TRAIN_DRIVE, date / VAL_DRIVE)
    clouds = [np.fromfile(p, "<f4").reshape(-1, 4) for p in scans]
    cropped = dest / "depth_selection" / "val_selection_cropped"
    calib = read_kitti_raw_calibration(date / "calib_cam_to_cam.txt", date / "calib_velo_to_cam.txt")
    k = calib.camera(2, 1242, 375).K
    k[0, 2] -= (1242 - CROP[1]) // 2
    k[1, 2] -= 375 - CROP[0]
    for split, drive in (("train", TRAIN_DRIVE), ("val", VAL_DRIVE)):
        for key in ANNOTATED:
            i = int(key)
            lidar = projection(clouds[i], date)
            gt = projection(np.concatenate([clouds[i], clouds[i + 1]]), date)
            write_png(dest / "data_depth_velodyne" / split / drive / "proj_depth" / "velodyne_raw" / "image_02"
                      / f"{key}.png", lidar)
            write_png(dest / "data_depth_annotated" / split / drive / "proj_depth" / "groundtruth" / "image_02"
                      / f"{key}.png", gt)
            if split == "val":
                stem = f"{drive}_image_{key}_image_02"
                (cropped / "image").mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(cropped / "image" / f"{stem}.png"), crop(cv2.imread(str(images[i]))))
                write_png(cropped / "velodyne_raw" / f"{drive}_velodyne_raw_{key}_image_02.png", crop(lidar))
                write_png(cropped / "groundtruth_depth" / f"{drive}_groundtruth_depth_{key}_image_02.png", crop(gt))
                (cropped / "intrinsics").mkdir(parents=True, exist_ok=True)
                (cropped / "intrinsics" / f"{stem}.txt").write_text(" ".join(f"{x:e}" for x in k.ravel()) + "\n")
    return dest
