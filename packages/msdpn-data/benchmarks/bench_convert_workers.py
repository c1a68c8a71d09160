"""``convert --workers 2`` against ``--workers 1`` on four KITTI-size sequences.

Target (issue 15): on this 2-core machine ``--workers 2`` takes at most 0.65x the wall time of
``--workers 1``. Each round converts the same source both ways, one after the other, as the user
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
from msdpn_data.testing import kitti_nclt as fx
from msdpn_data.testing import sweeps

SEQUENCES = ("00", "01", "02", "03")
FRAMES, ROUNDS = 100, 3  # per sequence; rounds of both runs
TARGET_RATIO = 0.65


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


def test_two_workers_take_at_most_0_65_of_one(request: pytest.FixtureRequest, tmp_path: Path) -> None:
    options = request.config.getoption
    measuring = options("benchmark_enable") or not options("benchmark_disable")
    frames, rounds = (FRAMES, ROUNDS) if measuring else (2, 1)
    clouds = [sweeps.hdl64_sweep(i).points for i in range(frames)]
    src = fx.write_kitti_odometry(tmp_path / "src", dict.fromkeys(SEQUENCES, frames),
                                  clouds=lambda i: clouds[i])
    out = tmp_path / "k.h5"
    times: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(rounds):
        for workers in times:
            times[workers].append(convert(src, out, workers))
    assert len(open_store(out)) == len(SEQUENCES) * frames
    best = min(times[2]) / min(times[1])
    median = float(np.median(times[2]) / np.median(times[1]))
    total = len(SEQUENCES) * frames
    print(f"\n--workers 1: {total / min(times[1]):.1f} frames/s, --workers 2: {total / min(times[2]):.1f} "
          f"frames/s ({total} frames of 1242x375, 124k points, {len(SEQUENCES)} sequences): "
          f"ratio {best:.2f} (fastest runs; medians {median:.2f})")
    if measuring:
        assert best <= TARGET_RATIO
