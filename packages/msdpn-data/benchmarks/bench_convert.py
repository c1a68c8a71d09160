"""Conversion speed for KITTI-size frames: a 1242x375 PNG and a ~120k-point HDL-64E-like scan.

``pytest packages/msdpn-data/benchmarks/bench_convert.py --benchmark-enable`` measures it; the
frames/s figure is printed and stored in the benchmark's ``extra_info``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.store import open_store
from msdpn_data.testing import kitti_nclt as fx

FRAMES = 6


def hdl64_cloud(seed: int) -> np.ndarray:
    """``(64 * 1875, 4)`` float32: 64 rings from -24.8 to +2 deg in a 30 m cylinder with a wall."""
    rng = np.random.default_rng(seed)
    az = np.radians(np.linspace(-180.0, 180.0, 1875, endpoint=False))
    elev = np.radians(np.linspace(-24.8, 2.0, 64))
    a, e = np.meshgrid(az, elev)
    rho = fx.scene_rho(a.ravel()) + rng.normal(0.0, 0.02, a.size)
    pts = np.stack([rho * np.cos(a.ravel()), rho * np.sin(a.ravel()), rho * np.tan(e.ravel()),
                    rng.uniform(0, 1, a.size)], axis=1)
    return pts.astype(np.float32)


def test_convert_kitti_frames_per_second(benchmark, tmp_path: Path) -> None:  # noqa: ANN001
    src = fx.write_kitti_odometry(tmp_path / "src", {"00": FRAMES})
    for i in range(FRAMES):
        hdl64_cloud(i).tofile(src / "sequences" / "00" / "velodyne" / f"{i:06d}.bin")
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
        print(f"\nKITTI conversion: {fps:.1f} frames/s ({FRAMES} frames of 1242x375, 120k points)")
