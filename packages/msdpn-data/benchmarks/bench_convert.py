"""Conversion speed for KITTI-size frames: a 1242x375 PNG and a ~124k-point HDL-64E sweep.

The sweeps are real-like (:func:`msdpn_test_helpers.sweeps.hdl64_sweep`: stored laser by laser
as KITTI stores them, with no-returns missing). ``pytest packages/msdpn-data/benchmarks/bench_convert.py
--benchmark-enable`` measures it; the frames/s figure is printed and stored in the benchmark's
``extra_info``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.store import open_store
from msdpn_test_helpers import kitti_nclt as fx
from msdpn_test_helpers import sweeps

FRAMES = 6


def test_convert_kitti_frames_per_second(benchmark, tmp_path: Path) -> None:  # noqa: ANN001
    src = fx.write_kitti_odometry(tmp_path / "src", {"00": FRAMES},
                                  clouds=lambda i: sweeps.hdl64_sweep(i).points)
    out = tmp_path / "k.h5"

    def convert() -> None:
        shutil.rmtree(out.with_name(out.name + ".partial"), ignore_errors=True)
        out.unlink(missing_ok=True)
        result = CliRunner().invoke(main, ["convert", "kitti", str(src), "--out", str(out), "--no-progress"])
        assert result.exit_code == 0, result.output

    benchmark.pedantic(convert, rounds=3, iterations=1)
    assert len(open_store(out)) == FRAMES
    if benchmark.stats is not None:
        fps = FRAMES / benchmark.stats.stats.mean
        benchmark.extra_info["frames_per_second"] = fps
        print(f"\nKITTI conversion: {fps:.1f} frames/s ({FRAMES} frames of 1242x375, 124k points)")
