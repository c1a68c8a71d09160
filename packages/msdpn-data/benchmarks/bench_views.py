"""View throughput: samples/s from HDF5 and zarr stores against KITTI-style raw files.

Every path renders the same frames into the same samples (228x304, ``ref-d``, 50% random beam
dropout, one process, OpenCV, torch and Blosc on one thread, so the numbers are per core). The
raw path is what a loader without a store does per frame: decode the colour PNG with OpenCV,
read the Velodyne ``.bin`` and project it (z-buffered) into the camera for the ground truth,
read the 2D scan's ``.bin``; it then renders with the same :meth:`DepthView.render_many`. The
stores are read as one batch of all the frames (``DepthView.__getitems__``, what a DataLoader
worker calls) and, for comparison, one ``view[i]`` at a time.

The frames are 640x480 (the paper's KAIST camera before its resize to 304x228), with a
115k-point Velodyne-like cloud and a 1081-beam 270 deg 2D scan of a box-shaped room.

Measure: ``pytest packages/msdpn-data/benchmarks/bench_views.py --benchmark-enable -s``
(add ``--benchmark-timer=time.process_time`` on a shared machine to count CPU time only).
``test_targets`` runs twice: alone, and loaded, with this process on one core and a training
step (torch convolutions, forward, backward, Adam, one thread) busy on another, as in a 2-core
machine whose other core trains.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import torch
from msdpn_core.calibration.kitti import read_kitti_odometry_calibration
from msdpn_core.camera import PinholeCamera
from msdpn_core.projection import depth_image, project_points
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform
from msdpn_data.augment import AugmentConfig
from msdpn_data.loading import keep_freed_memory
from msdpn_data.store import StoreWriter
from msdpn_data.views import DepthView, DropoutConfig
from numcodecs import blosc

FRAMES = 16
HEIGHT, WIDTH = 480, 640
SIZE = (228, 304)
#: Velodyne axes (x forward, y left, z up) in camera axes (x right, y down, z forward).
VELO_AXES = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
SCAN = {"angle_min": np.deg2rad(-135.0), "angle_increment": np.deg2rad(0.25), "range_min": 0.02,
        "range_max": 20.0}


@dataclass(frozen=True)
class BenchData:
    raw: Path
    h5: Path
    zarr: Path


def room_ranges(directions: np.ndarray, k: int) -> np.ndarray:
    """Distance from the sensor along unit ``directions`` ``(N, 3)`` to the walls of frame ``k``."""
    lo = np.array([-5.0 + 0.1 * k, -4.0, -1.3])
    hi = np.array([6.0 - 0.1 * k, 3.5, 1.7])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(directions > 0, hi / directions, lo / directions)
    t[~np.isfinite(t) | (t <= 0)] = np.inf
    return t.min(axis=1)


def velodyne_cloud(k: int, rng: np.random.Generator) -> np.ndarray:
    """``(N, 4)`` float32 x, y, z, reflectance: 64 rings x 1800 azimuths, as KITTI stores it."""
    el = np.deg2rad(np.linspace(-15.0, 15.0, 64))[:, None]
    az = np.deg2rad(np.arange(1800) * 0.2)[None, :]
    d = np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), -1)
    d = d.reshape(-1, 3)
    r = room_ranges(d, k) + rng.normal(0, 0.01, len(d))
    return np.concatenate([d * r[:, None], rng.random((len(d), 1))], 1).astype(np.float32)


def image(k: int, noise: np.ndarray) -> np.ndarray:
    """A smooth pattern plus sensor-like noise (``noise`` ``(H, W, 3)``), so PNG and the store's
    codec compress it about as much as a photograph."""
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    base = np.stack([(u * 0.3 + v * 0.2 + 9 * k) % 256, (v * 0.4) % 256,
                     (u * 0.1 + 40 * np.sin(u / 30.0)) % 256], -1)
    return np.clip(base + np.roll(noise, 7 * k, axis=1), 0, 255).astype(np.uint8)


def write_calib(path: Path, camera: PinholeCamera, velo_to_cam: RigidTransform) -> None:
    p = np.concatenate([camera.K, np.zeros((3, 1))], 1).reshape(-1)
    rows = [f"P{i}: " + " ".join(f"{x:.12e}" for x in p) for i in range(4)]
    rows.append("Tr: " + " ".join(f"{x:.12e}" for x in velo_to_cam.matrix[:3].reshape(-1)))
    path.write_text("\n".join(rows) + "\n")


def ground_truth(cloud: np.ndarray, camera: PinholeCamera, velo_to_cam: RigidTransform) -> np.ndarray:
    """The Velodyne projected into the camera, z-buffered: ``(H, W)`` float32 metres, 0 = none."""
    return depth_image(project_points(velo_to_cam.apply(cloud[:, :3]), camera), camera)


def numpy_openblas() -> ctypes.CDLL | None:
    """numpy's bundled OpenBLAS, whose threads would otherwise share the measured core (on a
    busy machine its thread pool turns a 115k x 3 matmul from 2 ms into 50+ ms)."""
    for lib in sorted((Path(np.__file__).parent.parent / "numpy.libs").glob("libscipy_openblas*.so")):
        handle = ctypes.CDLL(str(lib))
        if hasattr(handle, "scipy_openblas_set_num_threads64_"):
            return handle
    return None


@pytest.fixture(scope="module")
def single_thread() -> Iterator[None]:
    """OpenCV, torch, Blosc and numpy's BLAS on one thread: the numbers are per core. The
    process is also set up as msdpn's loader workers are (:mod:`msdpn_data.loading`: malloc
    keeps freed memory), which both the stores and the raw path profit from."""
    keep_freed_memory()
    cv_threads, torch_threads = cv2.getNumThreads(), torch.get_num_threads()
    blas = numpy_openblas()
    blas_threads = blas.scipy_openblas_get_num_threads64_() if blas is not None else None
    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    blosc_threads = blosc.set_nthreads(1)  # returns the previous count
    if blas is not None:
        blas.scipy_openblas_set_num_threads64_(1)
    yield
    cv2.setNumThreads(cv_threads)
    torch.set_num_threads(torch_threads)
    blosc.set_nthreads(blosc_threads)
    if blas is not None:
        blas.scipy_openblas_set_num_threads64_(blas_threads)


@pytest.fixture(scope="module")
def bench_data(tmp_path_factory: pytest.TempPathFactory, single_thread: None) -> BenchData:
    """The same frames as KITTI-style raw files and as HDF5 and zarr stores."""
    root = tmp_path_factory.mktemp("bench-views")
    raw = root / "raw"
    for sub in ("image_2", "velodyne", "scan"):
        (raw / sub).mkdir(parents=True)
    camera = PinholeCamera(fx=520.0, fy=520.0, cx=319.5, cy=239.5, width=WIDTH, height=HEIGHT)
    velo_to_cam = RigidTransform(VELO_AXES, [0.0, 0.08, -0.05])
    write_calib(raw / "calib.txt", camera, velo_to_cam)
    angles = SCAN["angle_min"] + np.arange(1081) * SCAN["angle_increment"]
    beams = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], 1)
    rng = np.random.default_rng(0)
    noise = rng.normal(0, 6, (HEIGHT, WIDTH, 3))
    frames = []
    for k in range(FRAMES):
        rgb, cloud = image(k, noise), velodyne_cloud(k, rng)
        ranges = (room_ranges(beams, k) + rng.normal(0, 0.01, len(beams))).astype(np.float32)
        cv2.imwrite(str(raw / "image_2" / f"{k:06d}.png"), rgb[..., ::-1])
        cloud.tofile(raw / "velodyne" / f"{k:06d}.bin")
        ranges.tofile(raw / "scan" / f"{k:06d}.bin")
        frames.append((rgb, ground_truth(cloud, camera, velo_to_cam), LaserScan(ranges, **SCAN)))
    paths = {"h5": root / "bench.h5", "zarr": root / "bench.zarr"}
    for path in paths.values():
        with StoreWriter.open(path, dataset="bench", depth_units="m", depth_range=(0.1, 20.0),
                              command="bench_views", options={}) as w:
            w.add_sequence("00", camera=camera, laser_to_camera=velo_to_cam, provenance={"bench": True})
            for k, (rgb, gt, scan) in enumerate(frames):
                w.add_frame("00", key=f"{k:06d}", rgb=rgb, depth=gt, scan=scan, timestamp=0.1 * k, split="train")
    return BenchData(raw=raw, **paths)


@dataclass(frozen=True)
class RawFrame:
    """What :meth:`DepthView.render` needs, read from the raw files."""

    index: int
    rgb: np.ndarray
    depth: np.ndarray
    scan: LaserScan
    sequence: str = "00"
    split: str = "train"
    timestamp: float = 0.0

    @property
    def key(self) -> str:
        return f"{self.index:06d}"


def read_raw(raw: Path, k: int, camera: PinholeCamera, velo_to_cam: RigidTransform) -> RawFrame:
    bgr = cv2.imread(str(raw / "image_2" / f"{k:06d}.png"), cv2.IMREAD_COLOR)
    cloud = np.fromfile(raw / "velodyne" / f"{k:06d}.bin", dtype=np.float32).reshape(-1, 4)
    ranges = np.fromfile(raw / "scan" / f"{k:06d}.bin", dtype=np.float32)
    return RawFrame(
        index=k, rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth=ground_truth(cloud, camera, velo_to_cam),
        scan=LaserScan(ranges, **SCAN),
    )


def view_of(path: Path, augment: AugmentConfig | None = None) -> DepthView:
    return DepthView(path, split="train", input_method="ref-d", size=SIZE,
                     dropout=DropoutConfig(mode="random", keep_ratio=0.5, seed=0), augment=augment)


def raw_epoch(bench_data: BenchData) -> Callable[[], list[dict[str, Any]]]:
    """One pass over the raw files, rendered in one batch like the stores' samples."""
    calib = read_kitti_odometry_calibration(bench_data.raw / "calib.txt")
    camera, velo_to_cam = calib.camera(2, WIDTH, HEIGHT), calib.velo_to_camera(2)
    view = view_of(bench_data.zarr)  # only for its geometry and rendering
    return lambda: view.render_many([read_raw(bench_data.raw, k, camera, velo_to_cam) for k in range(FRAMES)])


def report(benchmark: Any, what: str) -> None:
    stats = getattr(benchmark, "stats", None)
    if stats is not None:  # None when run with --benchmark-disable (the suite's smoke run)
        benchmark.extra_info["samples_per_s"] = round(FRAMES / stats.stats.mean, 1)
        benchmark.extra_info["path"] = what


@pytest.mark.parametrize("backend", ["h5", "zarr"])
def test_view_throughput(benchmark: Any, bench_data: BenchData, single_thread: None, backend: str) -> None:
    """One batch of all the frames, fetched the way a DataLoader worker fetches a batch."""
    view = view_of(getattr(bench_data, backend))
    samples = benchmark(lambda: view.__getitems__(list(range(len(view)))))
    assert len(samples) == FRAMES and samples[0]["ref_d"].shape == (1, *SIZE)
    report(benchmark, f"{backend} store, eval view, one batch")


@pytest.mark.parametrize("backend", ["h5"])
def test_view_throughput_one_by_one(benchmark: Any, bench_data: BenchData, single_thread: None, backend: str) -> None:
    """``view[i]`` frame by frame (a DataLoader with ``batch_size=None``)."""
    view = view_of(getattr(bench_data, backend))
    samples = benchmark(lambda: [view[i] for i in range(len(view))])
    assert len(samples) == FRAMES
    report(benchmark, f"{backend} store, eval view, view[i] one by one")


@pytest.mark.parametrize("backend", ["zarr"])
def test_view_throughput_augmented(benchmark: Any, bench_data: BenchData, single_thread: None, backend: str) -> None:
    view = view_of(getattr(bench_data, backend), AugmentConfig())
    assert len(benchmark(lambda: view.__getitems__(list(range(len(view)))))) == FRAMES
    report(benchmark, f"{backend} store, training view (scale, rotation, flip, colour), one batch")


def test_raw_kitti_style_throughput(benchmark: Any, bench_data: BenchData, single_thread: None) -> None:
    samples = benchmark(raw_epoch(bench_data))
    store_sample = view_of(bench_data.zarr)[5]
    raw_sample = samples[5]
    # Same frames, same sample: the store keeps depth to the millimetre.
    torch.testing.assert_close(raw_sample["gt"], store_sample["gt"], atol=5e-4, rtol=0)
    assert torch.equal(raw_sample["rgb"], store_sample["rgb"])
    assert torch.equal(raw_sample["ref_d"], store_sample["ref_d"])
    report(benchmark, "KITTI-style raw files (PNG + Velodyne .bin + projection)")


#: The targets (issue 4), per core: at least 500 samples/s from a store, and 10x the raw path.
TARGET_SAMPLES_PER_S, TARGET_RATIO = 500.0, 10.0
#: The load of the "loaded" runs: a training step on one thread, round after round, until killed.
TRAINING_LOAD = """
import torch
torch.set_num_threads(1)
net = torch.nn.Sequential(*[torch.nn.Conv2d(64, 64, 3, padding=1) for _ in range(4)])
x, optimizer = torch.rand(4, 64, 114, 152), torch.optim.Adam(net.parameters())
print("ready", flush=True)
while True:
    optimizer.zero_grad()
    net(x).abs().mean().backward()
    optimizer.step()
"""


@contextlib.contextmanager
def other_core_training() -> Iterator[None]:
    """This process on one core, :data:`TRAINING_LOAD` busy on another, for the block; on a
    one-core machine, the two share it."""
    before = os.sched_getaffinity(0)
    cores = sorted(before)
    os.sched_setaffinity(0, {cores[-1]})
    load = subprocess.Popen([sys.executable, "-c", TRAINING_LOAD], stdout=subprocess.PIPE, text=True,
                            preexec_fn=lambda: os.sched_setaffinity(0, {cores[0]}))
    try:
        assert load.stdout is not None and load.stdout.readline().strip() == "ready"
        yield
    finally:
        load.kill()
        load.wait()
        os.sched_setaffinity(0, before)
#: Rounds of the target check: each runs the raw path and both stores in turn, each path
#: ``WARMUP + TIMED`` epochs back to back (a loader worker's steady state) and times the last.
TARGET_ROUNDS, WARMUP, TIMED = 5, 2, 3


@pytest.mark.parametrize("load", ["alone", "loaded"])
def test_targets(request: pytest.FixtureRequest, bench_data: BenchData, single_thread: None, load: str) -> None:
    """Both stores against the targets, alone and with a training busy on the other core. The
    three paths take turns, round after round (CPU time), so that a slow spell of this shared
    machine slows all three alike; within its turn each path runs a few epochs back to back, as
    a loader worker does, and only the warm ones are timed. The minimum epoch of each path is
    compared (the estimate least disturbed by other processes); the median and the slowest
    epoch are printed beside it, the spread. Without ``--benchmark-enable`` (the test suite)
    one timed epoch of each path runs, alone, and only the timing is left unchecked: speed
    targets live in benchmark runs, not in the unit tests."""
    options = request.config.getoption
    measuring = options("benchmark_enable") or not options("benchmark_disable")
    if load == "loaded" and not measuring:
        pytest.skip("the loaded run is a measurement: --benchmark-enable")
    rounds, warmup, timed = (TARGET_ROUNDS, WARMUP, TIMED) if measuring else (1, 0, 1)
    views = {name: view_of(getattr(bench_data, name)) for name in ("h5", "zarr")}
    epochs = {"raw": raw_epoch(bench_data)} | {
        name: (lambda v=v: v.__getitems__(list(range(FRAMES)))) for name, v in views.items()
    }
    times: dict[str, list[float]] = {name: [] for name in epochs}
    with other_core_training() if load == "loaded" else contextlib.nullcontext():
        for _ in range(rounds):
            for name, epoch in epochs.items():
                for k in range(warmup + timed):
                    start = time.process_time()
                    assert len(epoch()) == FRAMES, name
                    if k >= warmup:
                        times[name].append(time.process_time() - start)
    raw_min, raw_median = min(times["raw"]), float(np.median(times["raw"]))
    for name in views:
        best, median, worst = min(times[name]), float(np.median(times[name])), max(times[name])
        print(f"{load}, {name}: {FRAMES / best:.0f} samples/s, {raw_min / best:.1f}x the raw path "
              f"(medians: {FRAMES / median:.0f} samples/s, {raw_median / median:.1f}x; "
              f"slowest epoch {FRAMES / worst:.0f} samples/s)")
        if measuring:
            assert FRAMES / best >= TARGET_SAMPLES_PER_S, name
            assert raw_min / best >= TARGET_RATIO, name
