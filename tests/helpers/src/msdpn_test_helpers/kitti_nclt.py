"""Writers of small KITTI and NCLT sources in the datasets' exact on-disk formats.

Binary layouts are written with ``numpy.tofile`` / ``struct`` exactly as the datasets define
them; calibration values are the real ones (KITTI odometry 00, raw 2011_09_26; NCLT Cam5),
except that the NCLT fixture is 1/8 of the Ladybug3 size to keep the U2D map small.

The scene is analytic so tests can compute the expected ground truth and scans themselves:
a Velodyne with rings at :data:`RING_ELEVATIONS` inside a cylinder of radius 30 m, with a wall
in front (|y| < 5 m) that ring ``k`` sees at x = 10 + 0.2 k m (so each ring has its own ranges),
stored ring by ring in KITTI's order. The KITTI writers take ``clouds`` to write other sweeps,
e.g. the real-like ones of :mod:`msdpn_test_helpers.sweeps`.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Collection
from pathlib import Path

import cv2
import numpy as np

# --- KITTI ---------------------------------------------------------------------------------------
KITTI_P2 = np.array([[7.215377e02, 0.0, 6.095593e02, 4.485728e01],
                     [0.0, 7.215377e02, 1.728540e02, 2.163791e-01],
                     [0.0, 0.0, 1.0, 2.745884e-03]])
KITTI_P0 = np.array([[7.188560e02, 0.0, 6.071928e02, 0.0],
                     [0.0, 7.188560e02, 1.852157e02, 0.0],
                     [0.0, 0.0, 1.0, 0.0]])
#: Odometry 00's Tr (Velodyne -> rectified cam0), 3x4 row-major.
KITTI_TR = np.array([4.276802385584e-04, -9.999672484946e-01, -8.084491683471e-03, -1.198459927713e-02,
                     -7.210626507497e-03, 8.081198471645e-03, -9.999413164504e-01, -5.403984729748e-02,
                     9.999738645903e-01, 4.859485810390e-04, -7.206933692422e-03, -2.921968648686e-01]).reshape(3, 4)
#: Raw 2011_09_26.
RAW_R_RECT_00 = np.array([9.999239e-01, 9.837760e-03, -7.445048e-03, -9.869795e-03, 9.999421e-01,
                          -4.278459e-03, 7.402527e-03, 4.351614e-03, 9.999631e-01]).reshape(3, 3)
RAW_VELO_R = np.array([7.533745e-03, -9.999714e-01, -6.166020e-04, 1.480249e-02, 7.280733e-04,
                       -9.998902e-01, 9.998621e-01, 7.523790e-03, 1.480755e-02]).reshape(3, 3)
RAW_VELO_T = np.array([-4.069766e-03, -7.631618e-02, -2.717806e-01])

KITTI_SIZE = (1242, 375)  # width, height
RING_ELEVATIONS = (-10.0, -8.0, -6.0, -4.0, -2.0, -1.5, -1.0, -0.5, 0.2, 1.0, 2.0)
CLOUD_AZ_STEP = 0.25  # degrees; azimuths at the centres of 0.25 deg scan bins
GAP_DEG = (100.0, 110.0)  # azimuths with no return (a dropout the scan must show as NaN)


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{v:.12e}" for v in np.asarray(values).reshape(-1))


def scene_rho(azimuth_rad: np.ndarray, wall_x: float = 10.0) -> np.ndarray:
    """Horizontal distance to the scene along an azimuth: wall at ``wall_x`` (|y| < 5), else r = 30."""
    rho = np.full(azimuth_rad.shape, 30.0)
    c = np.cos(azimuth_rad)
    with np.errstate(divide="ignore", invalid="ignore"):
        wall = np.where(c > 0, wall_x / c, np.inf)
    hit = (c > 0) & (np.abs(wall * np.sin(azimuth_rad)) < 5.0)
    return np.where(hit, wall, rho)


def scene_azimuths() -> np.ndarray:
    """Cloud azimuths in radians: bin centres of a 0.25 deg scan, minus the gap, in KITTI's
    firing order (counter-clockwise from straight ahead: 0 to 180 deg, then -180 to 0)."""
    az_deg = CLOUD_AZ_STEP / 2 + CLOUD_AZ_STEP * np.arange(int(360 / CLOUD_AZ_STEP))
    az_deg = np.where(az_deg >= 180.0, az_deg - 360.0, az_deg)
    keep = ~((az_deg >= GAP_DEG[0]) & (az_deg < GAP_DEG[1]))
    return np.radians(az_deg[keep])


def ring_wall_x(k: int, shift: float = 0.0) -> float:
    """Where ring ``k`` sees the front wall, metres."""
    return 10.0 + 0.2 * k + shift


def velodyne_cloud(shift: float = 0.0, height: float = 0.0) -> np.ndarray:
    """``(N, 4)`` float32 points of the scene, rings x azimuths; ``shift`` moves the wall in x;
    the lasers fire from ``(0, 0, height)``."""
    az = scene_azimuths()
    rows = []
    for k, elev in enumerate(RING_ELEVATIONS):
        rho = scene_rho(az, ring_wall_x(k, shift))
        pts = np.stack([rho * np.cos(az), rho * np.sin(az), height + rho * np.tan(np.radians(elev)),
                        np.full(az.shape, 0.1 * k)], axis=1)
        rows.append(pts)
    return np.concatenate(rows).astype(np.float32)


def noise_image(width: int, height: int, seed: int) -> np.ndarray:
    """``(H, W, 3)`` uint8 BGR, deterministic noise."""
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


def analytic_clouds(i: int) -> np.ndarray:
    """Frame ``i`` of the analytic scene: the wall 0.5 m farther each frame."""
    return velodyne_cloud(shift=0.5 * i)


def broken_slice_clouds(broken: Collection[int], keep: int = 20) -> Callable[[int], np.ndarray]:
    """:func:`analytic_clouds`, but in the frames ``broken`` the ring nearest 0 deg (the default
    slice) keeps only ``keep`` of its points, evenly spread: a scan of about ``keep`` valid beams."""
    ring = int(np.argmin(np.abs(RING_ELEVATIONS)))
    n = scene_azimuths().size

    def clouds(i: int) -> np.ndarray:
        cloud = analytic_clouds(i)
        if i not in broken:
            return cloud
        drop = np.arange(ring * n, (ring + 1) * n)
        drop = np.delete(drop, np.linspace(0, n - 1, keep).astype(int))
        return np.delete(cloud, drop, axis=0)

    return clouds


def write_kitti_odometry(root: Path, sequences: dict[str, int], size: tuple[int, int] = KITTI_SIZE,
                         missing_scan: tuple[str, int] | None = None,
                         clouds: Callable[[int], np.ndarray] = analytic_clouds) -> Path:
    """``root/dataset/sequences/NN/{image_2, velodyne, calib.txt, times.txt}``; returns ``root/dataset``.

    ``clouds(i)`` is frame ``i``'s ``(N, 4)`` float32 Velodyne sweep."""
    base = root / "dataset" / "sequences"
    for seq, n in sequences.items():
        d = base / seq
        (d / "image_2").mkdir(parents=True)
        (d / "velodyne").mkdir()
        calib = [f"P{i}: {_fmt(KITTI_P0 if i != 2 else KITTI_P2)}" for i in range(4)]
        calib.append(f"Tr: {_fmt(KITTI_TR)}")
        (d / "calib.txt").write_text("\n".join(calib) + "\n")
        (d / "times.txt").write_text("".join(f"{0.1036 * i:.6e}\n" for i in range(n)))
        for i in range(n):
            cv2.imwrite(str(d / "image_2" / f"{i:06d}.png"), noise_image(*size, seed=100 * int(seq) + i))
            if missing_scan != (seq, i):
                clouds(i).astype("<f4").tofile(d / "velodyne" / f"{i:06d}.bin")
    return root / "dataset"


def write_kitti_raw(root: Path, n: int, size: tuple[int, int] = KITTI_SIZE,
                    rect_size: tuple[int, int] | None = None,
                    clouds: Callable[[int], np.ndarray] = analytic_clouds) -> Path:
    """``root/2011_09_26/{calib_*.txt, 2011_09_26_drive_0001_sync/...}``; returns the date folder.

    ``clouds(i)`` is frame ``i``'s ``(N, 4)`` float32 Velodyne sweep."""
    date = root / "2011_09_26"
    drive = date / "2011_09_26_drive_0001_sync"
    rs = rect_size or size
    lines = ["calib_time: 09-Jan-2012 13:57:47", "corner_dist: 9.950000e-02"]
    for i in range(4):
        p = KITTI_P2 if i == 2 else KITTI_P0
        lines += [f"S_0{i}: 1.392000e+03 5.120000e+02", f"K_0{i}: {_fmt(p[:, :3])}",
                  f"D_0{i}: -3.7e-01 2.0e-01 1.2e-03 1.3e-03 -7.5e-02",
                  f"R_0{i}: {_fmt(np.eye(3))}", f"T_0{i}: {_fmt(np.zeros(3))}",
                  f"S_rect_0{i}: {rs[0]:.6e} {rs[1]:.6e}",
                  f"R_rect_0{i}: {_fmt(RAW_R_RECT_00 if i == 0 else np.eye(3))}",
                  f"P_rect_0{i}: {_fmt(p)}"]
    date.mkdir(parents=True)
    (date / "calib_cam_to_cam.txt").write_text("\n".join(lines) + "\n")
    (date / "calib_velo_to_cam.txt").write_text(
        f"calib_time: 15-Mar-2012 11:37:16\nR: {_fmt(RAW_VELO_R)}\nT: {_fmt(RAW_VELO_T)}\n"
        "delta_f: 0.000000e+00 0.000000e+00\ndelta_c: 0.000000e+00 0.000000e+00\n"
    )
    (drive / "image_02" / "data").mkdir(parents=True)
    (drive / "velodyne_points" / "data").mkdir(parents=True)
    stamps = [f"2011-09-26 13:02:{25 + i // 10:02d}.{(i % 10) * 103000000 + 964389:09d}" for i in range(n)]
    (drive / "image_02" / "timestamps.txt").write_text("\n".join(stamps) + "\n")
    (drive / "velodyne_points" / "timestamps.txt").write_text("\n".join(stamps) + "\n")
    for i in range(n):
        cv2.imwrite(str(drive / "image_02" / "data" / f"{i:010d}.png"), noise_image(*size, seed=i))
        clouds(i).astype("<f4").tofile(drive / "velodyne_points" / "data" / f"{i:010d}.bin")
    return date


# --- NCLT ----------------------------------------------------------------------------------------
NCLT_SCALE = 8  # the fixture's images are 1616/8 x 1232/8
NCLT_SIZE = (1616 // NCLT_SCALE, 1232 // NCLT_SCALE)  # (202, 154)
NCLT_K = np.array([[399.433184, 0.0, 826.361952], [0.0, 399.433184, 621.668624], [0.0, 0.0, 1.0]])
NCLT_X_LB3_C5 = np.array([0.041862, -0.001905, -0.000212, 160.868615, 89.914152, 160.619894])
X_BODY_LB3 = np.array([0.035, 0.002, -1.23, -179.93, -0.23, 0.50])
X_BODY_H30 = np.array([0.28, 0.0, -0.44, 180.0, 0.0, 0.0])
U2D_SHIFT = (2, 1)  # the fixture's distortion: undistorted (row, col) <- distorted (row + 1, col + 2)
WALL_X_BODY = 8.0  # the NCLT scene: a wall at body x = 8 m


def nclt_k() -> np.ndarray:
    """The fixture's intrinsics: NCLT's Cam5 K scaled to the small image (pixel centres kept)."""
    k = NCLT_K.copy()
    s = 1.0 / NCLT_SCALE
    k[0, 0] *= s
    k[1, 1] *= s
    k[0, 2] = (k[0, 2] + 0.5) * s - 0.5
    k[1, 2] = (k[1, 2] + 0.5) * s - 0.5
    return k


def ssc_to_homo(ssc: np.ndarray) -> np.ndarray:
    """The NCLT devkit's ssc -> 4x4 (x, y, z, roll, pitch, yaw in degrees), written out here."""
    r, p, h = np.radians(ssc[3:])
    sr, cr, sp, cp, sh, ch = np.sin(r), np.cos(r), np.sin(p), np.cos(p), np.sin(h), np.cos(h)
    m = np.eye(4)
    m[:3, :3] = [[ch * cp, -sh * cr + ch * sp * sr, sh * sr + ch * sp * cr],
                 [sh * cp, ch * cr + sh * sp * sr, -ch * sr + sh * sp * cr],
                 [-sp, cp * sr, cp * cr]]
    m[:3, 3] = ssc[:3]
    return m


def hokuyo_record(utime: int, ranges_m: np.ndarray) -> bytes:
    """One hokuyo_30m/4m record: ``<Q`` utime + ``<H`` per beam, value = (m + 100) / 0.005."""
    raw = np.clip(np.rint((np.asarray(ranges_m) + 100.0) / 0.005), 0, 65535).astype(int)
    return struct.pack("<Q", utime) + struct.pack(f"<{raw.size}H", *raw)


def h30_wall_ranges() -> np.ndarray:
    """Ranges (m) a UTM-30LX at its body pose sees to the wall x_body = 8 m; 0 m (no return) elsewhere."""
    a = np.radians(-135.0 + 0.25 * np.arange(1081))
    with np.errstate(divide="ignore"):
        r = (WALL_X_BODY - X_BODY_H30[0]) / np.cos(a)
    ok = (np.cos(a) > 0.2) & (r < 29.0)
    return np.where(ok, r, -100.0 + 0.0)  # raw value 0 = -100 m: no return


def velodyne_sync_points() -> np.ndarray:
    """``(N, 3)`` body-frame points on the wall x = 8 m, y in [-30, 30] (0.2 m apart), z in [-2, 0.5]."""
    y, z = np.meshgrid(np.linspace(-30.0, 30.0, 301), np.linspace(-2.0, 0.5, 26))
    return np.stack([np.full(y.size, WALL_X_BODY), y.ravel(), z.ravel()], axis=1)


def write_velodyne_sync(path: Path, points: np.ndarray) -> None:
    """``<HHHBB`` records: x, y, z as (m + 100) / 0.005, intensity, laser id."""
    q = np.rint((points + 100.0) / 0.005).astype("<u2")
    rec = np.zeros(points.shape[0], dtype=[("x", "<u2"), ("y", "<u2"), ("z", "<u2"), ("i", "u1"), ("l", "u1")])
    rec["x"], rec["y"], rec["z"] = q[:, 0], q[:, 1], q[:, 2]
    rec["i"] = 50
    rec["l"] = np.arange(points.shape[0]) % 32
    rec.tofile(path)


def write_u2d(path: Path, size: tuple[int, int]) -> None:
    """A U2D map (header ``W,H``, then ``row col v u``): a shift by :data:`U2D_SHIFT`."""
    w, h = size
    r, c = np.mgrid[0:h, 0:w]
    rows = np.stack([r.ravel(), c.ravel(), r.ravel() + U2D_SHIFT[1], c.ravel() + U2D_SHIFT[0]], axis=1)
    with open(path, "w") as f:
        f.write(f"{w},{h}\n")
        np.savetxt(f, rows, fmt="%d %d %.4f %.4f")


def write_nclt(root: Path, dates: dict[str, int], *, scan_gap_frame: int | None = None) -> Path:
    """``root/{cam_params/*, DATE/{lb3/Cam5/*.tiff, velodyne_sync/*.bin, hokuyo_30m.bin}}``.

    Images every 200 ms; Hokuyo scans every 25 ms, 3 ms after an image-aligned grid; velodyne_sync
    1 ms after each image. ``scan_gap_frame`` removes the scans near that image (it is skipped).
    """
    cp = root / "cam_params"
    cp.mkdir(parents=True)
    k = nclt_k()
    (cp / "K_cam5.csv").write_text("\n".join(",".join(f"{v:.6f}" for v in row) for row in k) + "\n")
    (cp / "x_lb3_c5.csv").write_text(",".join(f"{v:.6f}" for v in NCLT_X_LB3_C5) + "\n")
    write_u2d(cp / "U2D_Cam5_1616X1232.txt", NCLT_SIZE)
    for d, (date, n) in enumerate(dates.items()):
        base = root / date
        (base / "lb3" / "Cam5").mkdir(parents=True)
        (base / "velodyne_sync").mkdir()
        t0 = 1326030000_000000 + d * 10_000_000_000
        img_t = [t0 + 200_000 * i for i in range(n)]
        for i, t in enumerate(img_t):
            cv2.imwrite(str(base / "lb3" / "Cam5" / f"{t}.tiff"), noise_image(*NCLT_SIZE, seed=1000 * d + i))
            write_velodyne_sync(base / "velodyne_sync" / f"{t + 1000}.bin", velodyne_sync_points())
        scans = b""
        ranges = h30_wall_ranges()
        for j in range(8 * n):
            t = t0 - 100_000 + 25_000 * j + 3_000
            if scan_gap_frame is not None and abs(t - img_t[scan_gap_frame]) < 40_000:
                continue
            scans += hokuyo_record(t, ranges)
        (base / "hokuyo_30m.bin").write_bytes(scans)
    return root
