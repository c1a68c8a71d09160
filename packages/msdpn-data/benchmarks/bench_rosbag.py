"""Bag conversion speed: 640x480 rgb8 colour, 16UC1 aligned depth and 1081-beam scans at 40 Hz.

``pytest packages/msdpn-data/benchmarks/bench_rosbag.py --benchmark-enable`` measures it; the
frames/s figure is printed and stored in the benchmark's ``extra_info``. Both passes (the index
and the frames) and the store's assembly are timed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.store import open_store
from msdpn_data.testing import bags as fr

FRAMES = 30


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
def test_convert_rosbag_frames_per_second(benchmark, tmp_path: Path, fmt: str) -> None:  # noqa: ANN001
    scene = fr.Scene(width=640, height=480, beams=1081, frames=FRAMES, fx_scale=0.95)
    src = fr.write_bag(tmp_path / fr.bag_name(fmt), fr.BagSpec(fmt=fmt, scene=scene))
    out = tmp_path / "b.h5"

    def convert() -> None:
        shutil.rmtree(out.with_name(out.name + ".partial"), ignore_errors=True)
        out.unlink(missing_ok=True)
        result = CliRunner().invoke(main, ["convert", "rosbag", str(src), "--out", str(out), "--preset", "kaist",
                                           "--no-progress"])
        assert result.exit_code == 0, result.output

    benchmark.pedantic(convert, rounds=3, iterations=1)
    assert len(open_store(out)) == FRAMES
    if benchmark.stats is not None:
        fps = FRAMES / benchmark.stats.stats.mean
        benchmark.extra_info["frames_per_second"] = fps
        print(f"\n{fmt} bag conversion: {fps:.1f} frames/s ({FRAMES} frames of 640x480 rgb8 + 16UC1, 1081 beams)")
