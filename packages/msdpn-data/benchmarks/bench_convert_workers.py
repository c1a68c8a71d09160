"""``convert --workers 2`` against ``--workers 1``: on four KITTI-size sequences of the fixture's
images and real-like sweeps, and on 160 real KITTI raw frames (four drives of the shared
sample's five frames repeated, :func:`msdpn_test_helpers.sweeps.real_kitti_drives`).

Target (issues 15 and 23): on this 2-core machine ``--workers 2`` takes at most 0.65x the wall
time of ``--workers 1``, on both. Each round converts the same source both ways, one after the other, as the user
would (``python -m msdpn_data.cli`` in a subprocess: spawning the workers is part of the cost),
so that a slow spell of the shared machine slows both alike; the ratio of the fastest runs is
checked (the estimate least disturbed by other processes) and the median ratio printed beside
it. Both runs get one BLAS and OpenCV thread (``workers.THREAD_LIMITS``), as the workers do:
otherwise ``--workers 1``'s numpy spins a thread per core, which costs it CPU time and, with
other jobs on the machine, wall time too, and the ratio would measure that instead. ``pytest packages/msdpn-data/benchmarks/bench_convert_workers.py --benchmark-enable``
measures; in the test suite one small round runs and the timing is left unchecked.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from msdpn_data.converters.workers import THREAD_LIMITS
from msdpn_data.store import open_store
from msdpn_test_helpers import kitti_nclt as fx
from msdpn_test_helpers import sweeps
from msdpn_test_helpers.real import shared_data_dir

SEQUENCES = ("00", "01", "02", "03")
FRAMES, ROUNDS = 100, 3  # per sequence; rounds of both runs
REAL_DRIVES, REAL_FRAMES, REAL_ROUNDS = 4, 40, 5  # the 160 real frames
TARGET_RATIO = 0.65
_SHARED = shared_data_dir(Path(__file__))
SAMPLE = _SHARED / sweeps.KITTI_SAMPLE if _SHARED is not None else None


def convert(src: Path, out: Path, workers: int) -> float:
    """Seconds of wall time ``msdpn-data convert kitti SRC --out OUT --workers N`` takes."""
    shutil.rmtree(out.with_name(out.name + ".partial"), ignore_errors=True)
    out.unlink(missing_ok=True)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "msdpn_data.cli", "convert", "kitti", str(src),
                           "--out", str(out), "--no-progress", "--workers", str(workers)],
                          capture_output=True, text=True, timeout=600,
                          env=os.environ | dict.fromkeys(THREAD_LIMITS, "1"))
    seconds = time.perf_counter() - start
    assert done.returncode == 0, done.stderr
    return seconds


def measuring(request: pytest.FixtureRequest) -> bool:
    options = request.config.getoption
    return bool(options("benchmark_enable") or not options("benchmark_disable"))


def ratio(src: Path, out: Path, rounds: int, what: str) -> float:
    """Convert ``src`` with one worker then two, ``rounds`` times; print the frames/s of the
    fastest runs, their ratio, the medians' and the spread; return the fastest runs' ratio."""
    times: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(rounds):
        for workers in times:
            times[workers].append(convert(src, out, workers))
    total = len(open_store(out))
    best = min(times[2]) / min(times[1])
    median = float(np.median(times[2]) / np.median(times[1]))
    spread = {w: f"{min(t):.2f}-{max(t):.2f} s" for w, t in times.items()}
    print(f"\n{what}: --workers 1: {total / min(times[1]):.1f} frames/s, --workers 2: "
          f"{total / min(times[2]):.1f} frames/s ({total} frames): ratio {best:.2f} (fastest runs; "
          f"medians {median:.2f}; runs of 1 worker {spread[1]}, of 2 {spread[2]}; load {os.getloadavg()[0]:.1f})")
    return best


def test_two_workers_take_at_most_0_65_of_one(request: pytest.FixtureRequest, tmp_path: Path) -> None:
    frames, rounds = (FRAMES, ROUNDS) if measuring(request) else (2, 1)
    clouds = [sweeps.hdl64_sweep(i).points for i in range(frames)]
    src = fx.write_kitti_odometry(tmp_path / "src", dict.fromkeys(SEQUENCES, frames),
                                  clouds=lambda i: clouds[i])
    best = ratio(src, tmp_path / "k.h5", rounds, f"{len(SEQUENCES)} sequences of 1242x375, 124k points")
    if measuring(request):
        assert best <= TARGET_RATIO


@pytest.mark.skipif(SAMPLE is None or not SAMPLE.is_dir(),
                    reason="shared real KITTI sample not found: set MSDPN_SHARED_DATA or put it at "
                           "<repository root>/../shared/data")
def test_two_workers_on_real_kitti_frames(request: pytest.FixtureRequest, tmp_path: Path) -> None:
    frames, rounds = (REAL_FRAMES, REAL_ROUNDS) if measuring(request) else (2, 1)
    src = sweeps.real_kitti_drives(tmp_path / "src", SAMPLE, REAL_DRIVES, frames)
    best = ratio(src.parent, tmp_path / "r.h5", rounds, f"{REAL_DRIVES} real KITTI raw drives")
    if measuring(request):
        assert best <= TARGET_RATIO
