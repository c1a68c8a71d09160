"""Velodyne HDL-64E sweeps that behave like KITTI's real ones, and the real KITTI samples.

What a real KITTI sweep is like (measured on the five real 2011_09_26 frames; see the 2D slice
section of docs/datasets/kitti.md), and what :func:`hdl64_sweep` reproduces:

- **Storage order.** The ``.bin`` holds the 64 lasers one after the other, the top laser first;
  each laser's points run counter-clockwise (``atan2(y, x)`` rising) from azimuth 0 (straight
  ahead) round to 360 deg, stepping back by at most hundredths of a degree.
- **No-returns** are missing points, not zeros or NaN: nothing within 80 m (sky, open road), the
  car itself (nothing within about 2.5 m), and dark or specular surfaces (random dropouts).
- **Uneven lasers.** The elevations are individually calibrated: here 0.33-0.5 deg apart at
  random (0.25-0.65 deg on the real sweeps).
- **Firing points above and ahead of the origin**: a laser's returns lie on a cone
  ``z = h + rho tan(e)`` whose apex ``h`` is 0.198-0.209 m for the upper block of 32 lasers and
  0.116-0.126 m for the lower block, and here each laser fires from 5 cm out along its beam;
  seen from the origin, a ring's elevation changes with range.
- **Blur**: 90 % of a ring's returns within about 0.1 deg of elevation. Real returns lie on
  their cone within 0.002 deg, and their blur (0.06-0.09 deg seen from one common height) comes
  from the firing points; the fixture adds Gaussian jitter on top, so it is harder than they are.

The scene is a street: a ground plane 1.73 m below the sensor (the KITTI car's mounting height),
house fronts on both sides with an alley between two of them, parked cars, a van ahead, a pole.
"""

from __future__ import annotations

import gzip
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from msdpn_test_helpers.real import shared_data_dir

#: Azimuth step of one laser, degrees (the real sweeps' median: 0.179 at 10 Hz).
AZIMUTH_STEP_DEG = 0.18
#: Returns are kept from this to this 3D range, metres (the real sweeps: 1.46-80.0 m).
RANGE_LIMITS = (2.5, 80.0)
#: The ground, metres below the Velodyne origin.
GROUND_Z = -1.73
#: The street's boxes (x0, x1, y0, y1, z0, z1) in metres, Velodyne frame of frame 0.
STREET_BOXES = np.array([
    [-40.0, 10.0, 7.0, 25.0, GROUND_Z, 12.0],     # houses on the left, then the alley ...
    [16.0, 60.0, 7.0, 25.0, GROUND_Z, 12.0],      # ... and more houses
    [-50.0, 80.0, 35.0, 50.0, GROUND_Z, 15.0],    # the block behind the alley
    [-30.0, 45.0, -25.0, -6.5, GROUND_Z, 10.0],   # houses on the right
    [6.0, 10.5, 4.0, 5.8, GROUND_Z, -0.25],       # parked car, left
    [-14.0, -9.5, -5.6, -3.8, GROUND_Z, -0.3],    # parked car, right
    [18.0, 24.0, -1.0, 1.0, GROUND_Z, 0.9],       # van ahead
    [4.0, 4.3, -3.6, -3.3, GROUND_Z, 4.0],        # pole
])
#: The car drives forward this far between frames, metres (10 m/s at 10 Hz).
FRAME_STEP_M = 1.0


@dataclass(frozen=True)
class Lasers:
    """A multi-beam lidar's lasers, top first (their storage order in KITTI).

    Attributes:
        elevation_deg: ``(L,)`` each beam's elevation from its firing point, degrees, descending.
        height: ``(L,)`` metres above the origin each laser fires from.
        ahead: ``(L,)`` metres out from the spin axis, along the beam, each laser fires from.
        phase_deg: ``(L,)`` each laser's first azimuth after the seam, degrees.
    """

    elevation_deg: np.ndarray
    height: np.ndarray
    ahead: np.ndarray
    phase_deg: np.ndarray


def hdl64_lasers(seed: int = 64) -> Lasers:
    """An HDL-64E: 64 lasers from +2 deg down, 0.33-0.5 deg apart (random, fixed by ``seed``),
    two blocks of 32 firing from the heights fitted on the real sweeps, 5 cm out from the axis."""
    rng = np.random.default_rng(seed)
    elevation = 2.0 - np.r_[0.0, np.cumsum(rng.uniform(0.33, 0.5, 63))]
    height = np.r_[np.linspace(0.209, 0.198, 32), np.linspace(0.126, 0.116, 32)]
    return Lasers(elevation, height, np.full(64, 0.05), rng.uniform(0.0, AZIMUTH_STEP_DEG, 64))


@dataclass(frozen=True)
class Sweep:
    """One sweep: ``points`` ``(N, 4)`` float32 (x, y, z metres, reflectance) in KITTI's order,
    and ``laser`` ``(N,)`` the index (into :class:`Lasers`) of the laser that fired each."""

    points: np.ndarray
    laser: np.ndarray

    def write_bin(self, path: Path) -> Path:
        """Write the points as a KITTI ``.bin`` (little-endian float32 x, y, z, reflectance)."""
        self.points.astype("<f4").tofile(path)
        return path


def cast_street(origin: np.ndarray, direction: np.ndarray, shift_x: float = 0.0) -> np.ndarray:
    """Distance along each ray to the street (ground and :data:`STREET_BOXES` moved by ``shift_x``
    in x), ``inf`` where it hits nothing. ``origin``, ``direction`` ``(M, 3)`` metres, unit."""
    boxes = STREET_BOXES + np.array([shift_x, shift_x, 0, 0, 0, 0])
    lo, hi = boxes[:, 0::2], boxes[:, 1::2]  # (B, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / direction[:, None, :]  # (M, 1, 3)
        t0, t1 = (lo - origin[:, None]) * inv, (hi - origin[:, None]) * inv
        near = np.minimum(t0, t1).max(axis=2)
        far = np.maximum(t0, t1).min(axis=2)
        ground = np.where(direction[:, 2] < 0, (GROUND_Z - origin[:, 2]) / direction[:, 2], np.inf)
    box = np.where((near <= far) & (near > 0), near, np.inf).min(axis=1)
    return np.minimum(box, ground)


def hdl64_sweep(frame: int = 0, *, lasers: Lasers | None = None, blur_deg: float = 0.1,
                dropout: float = 0.02, seed: int = 0) -> Sweep:
    """A real-like sweep of the street, the car ``frame`` steps down it.

    Args:
        frame: the car has driven ``frame * FRAME_STEP_M`` metres forward.
        lasers: the lidar; default :func:`hdl64_lasers`.
        blur_deg: each ring's elevation blur: 90 % of its returns' Gaussian elevation jitter
            lies within a band this wide, degrees.
        dropout: the fraction of returns lost at random (dark or specular surfaces).
        seed: the jitter, dropouts and reflectances.
    """
    lasers = lasers or hdl64_lasers()
    rng = np.random.default_rng((seed, frame))
    fires = int(np.ceil(360.0 / AZIMUTH_STEP_DEG))
    n = lasers.elevation_deg.size
    laser = np.repeat(np.arange(n), fires)  # laser by laser, each from azimuth 0 up
    az = np.radians(np.tile(np.arange(fires) * AZIMUTH_STEP_DEG, n) + lasers.phase_deg[laser]
                    + rng.normal(0.0, 0.005, laser.size))
    el = np.radians(lasers.elevation_deg[laser] + rng.normal(0.0, blur_deg / 3.29, laser.size))
    direction = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    origin = np.stack([lasers.ahead[laser] * np.cos(az), lasers.ahead[laser] * np.sin(az),
                       lasers.height[laser]], axis=1)
    t = cast_street(origin, direction, -FRAME_STEP_M * frame)
    xyz = origin + t[:, None] * direction
    r = np.linalg.norm(xyz, axis=1)
    keep = ((r >= RANGE_LIMITS[0]) & (r <= RANGE_LIMITS[1]) & (az >= 0) & (az < 2 * np.pi)
            & (rng.random(laser.size) >= dropout))
    reflectance = np.round(rng.uniform(0.0, 0.99, laser.size), 2)
    points = np.c_[xyz, reflectance][keep].astype(np.float32)
    return Sweep(points, laser[keep])


# --- the real samples -----------------------------------------------------------------------
#: The shared real KITTI sample, relative to the shared data folder (/work/shared/data/README.md).
KITTI_SAMPLE = Path("kitti-raw-2011_09_26-sample") / "2011_09_26"
#: The drive folder the raw-layout converter expects (the sample's drive number was lost).
KITTI_DRIVE = "2011_09_26_drive_0001_sync"


def real_samples(test_file: str | Path) -> tuple[Path, Path | None]:
    """The real KITTI frames a test file beside ``tests/data`` can use: the one committed to the
    repository (``tests/data/kitti-raw-2011_09_26``, always there) and the shared folder's
    five-frame sample (``None`` where the shared data folder is absent)."""
    committed = Path(test_file).parent / "data" / "kitti-raw-2011_09_26"
    shared = shared_data_dir(Path(test_file))
    return committed, shared / KITTI_SAMPLE if shared is not None else None


def read_velodyne_gz(path: Path) -> np.ndarray:
    """A gzipped KITTI ``.bin`` -> ``(N, 4)`` float32 (x, y, z metres, reflectance)."""
    return np.frombuffer(gzip.decompress(Path(path).read_bytes()), dtype="<f4").reshape(-1, 4)


def lay_out_kitti_raw(dest: Path, calib_dir: Path, images: list[Path], sweeps: list[Path]) -> Path:
    """Copy real frames into the raw layout the converter expects; returns the date folder.

    ``dest/2011_09_26/{calib_cam_to_cam.txt, calib_velo_to_cam.txt}`` from ``calib_dir``, and
    ``2011_09_26_drive_0001_sync/{image_02, velodyne_points}/data/`` numbered from 0, with a
    10 Hz ``image_02/timestamps.txt``. A sweep ending in ``.gz`` is decompressed.
    """
    date = Path(dest) / "2011_09_26"
    drive = date / KITTI_DRIVE
    (drive / "image_02" / "data").mkdir(parents=True)
    (drive / "velodyne_points" / "data").mkdir(parents=True)
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt"):
        shutil.copy(Path(calib_dir) / name, date / name)
    for i, (image, sweep) in enumerate(zip(images, sweeps, strict=True)):
        shutil.copy(image, drive / "image_02" / "data" / f"{i:010d}.png")
        target = drive / "velodyne_points" / "data" / f"{i:010d}.bin"
        if Path(sweep).suffix == ".gz":
            read_velodyne_gz(sweep).tofile(target)
        else:
            shutil.copy(sweep, target)
    stamps = [f"2011-09-26 13:02:{25 + i // 10:02d}.{i % 10 * 100_000_000:09d}" for i in range(len(images))]
    (drive / "image_02" / "timestamps.txt").write_text("\n".join(stamps) + "\n")
    return date


def real_kitti_drives(dest: Path, sample: Path, drives: int, frames: int) -> Path:
    """``drives`` raw-layout drives (``2011_09_26_drive_0001_sync``, ``..._0002_sync``, ...) of
    ``frames`` frames each, the real sample's five frames repeated in order; returns the date
    folder. Converting them is real work on real frames (what the workers' benchmark times)."""
    pngs = sorted((sample / "frames" / "image_02" / "data").glob("*.png"))
    bins = sorted((sample / "frames" / "velodyne_points" / "data").glob("*.bin"))
    picks = [i % len(pngs) for i in range(frames)]
    date = lay_out_kitti_raw(dest, sample, [pngs[i] for i in picks], [bins[i] for i in picks])
    for k in range(2, drives + 1):
        shutil.copytree(date / KITTI_DRIVE, date / KITTI_DRIVE.replace("_0001_", f"_{k:04d}_"))
    return date
