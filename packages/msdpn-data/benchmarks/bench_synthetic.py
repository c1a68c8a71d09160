"""Synthetic data generation at 304x228: rendering alone, and rendering + writing the store.

Run ``pytest packages/msdpn-data/benchmarks/bench_synthetic.py --benchmark-enable``; frames/s is
``FRAMES / mean`` (also in ``extra_info``). The default dataset (2,200 frames) should take a few
minutes on 2 cores, i.e. well over 10 frames/s here.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from msdpn_data.synthetic.generate import (
    SequenceRenderer,
    SynthConfig,
    plan_sequences,
    write_synthetic,
)

FRAMES = 24


@pytest.mark.parametrize("family", ["indoor", "street"])
def test_render_frames(benchmark, family: str) -> None:  # noqa: ANN001
    cfg = SynthConfig(family=family, frames=FRAMES, test_frames=0, min_length=FRAMES, max_length=FRAMES)
    renderer = SequenceRenderer(cfg, plan_sequences(cfg)[0])
    frames = benchmark(lambda: [renderer.render(i) for i in range(FRAMES)])
    assert len(frames) == FRAMES and frames[0].rgb.shape == (228, 304, 3)
    benchmark.extra_info["frames_per_s"] = FRAMES / benchmark.stats.stats.mean if benchmark.stats else None


def test_generate_store(benchmark, tmp_path: Path) -> None:  # noqa: ANN001
    cfg = SynthConfig(frames=FRAMES, test_frames=0)
    counter = itertools.count()

    def run() -> dict:
        return write_synthetic(cfg, tmp_path / f"s{next(counter)}.h5", progress=False)

    summary = benchmark(run)
    assert summary["written"] == FRAMES
    benchmark.extra_info["frames_per_s"] = FRAMES / benchmark.stats.stats.mean if benchmark.stats else None
