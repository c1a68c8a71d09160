"""Speed of the 2D slice of a real KITTI HDL-64E sweep, as a ratio to reading the sweep's ``.bin``.

The sweep is the committed real frame (tests/data/kitti-raw-2011_09_26, 114,278 points). The
slice is what the converter does per frame: find the rings from the storage order, fit their
cones, keep the one nearest 0 deg and resample it into 1,440 beams. The baseline, measured in
the same run, is ``read_kitti_velodyne`` of the same sweep.

``pytest packages/msdpn-data/benchmarks/bench_slice.py --benchmark-enable`` measures it; the
ratio is printed and stored in the benchmark's ``extra_info``.
"""

from __future__ import annotations

import timeit
from pathlib import Path

import numpy as np
from msdpn_data.converters.velodyne import SliceConfig, read_kitti_velodyne, simulate_scan
from msdpn_test_helpers.sweeps import read_velodyne_gz

SWEEP = Path(__file__).parents[1] / "tests" / "data" / "kitti-raw-2011_09_26" / "0000000000.bin.gz"


def test_slice_real_sweep(benchmark, tmp_path: Path) -> None:  # noqa: ANN001
    path = tmp_path / "0000000000.bin"
    read_velodyne_gz(SWEEP).tofile(path)
    cloud = read_kitti_velodyne(path)
    scan = benchmark(simulate_scan, cloud, SliceConfig())
    assert np.isfinite(scan.ranges).sum() >= 720
    if benchmark.stats is not None:
        read_s = min(timeit.repeat(lambda: read_kitti_velodyne(path), number=1, repeat=200))
        ratio = benchmark.stats.stats.min / read_s
        benchmark.extra_info.update(read_bin_s=read_s, slice_to_read_ratio=ratio)
        print(f"\nslice of a real {len(cloud)}-point sweep: {benchmark.stats.stats.min * 1e3:.2f} ms, "
              f"{ratio:.1f} x reading its .bin ({read_s * 1e3:.3f} ms)")
