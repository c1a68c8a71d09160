"""The dry-run estimate against the run it estimates: :func:`msdpn_bench.estimate.run_seconds`
with figures measured afresh (an empty timing cache), then the run itself timed, training and
evaluation, in the same process. The target: the estimate within 1.5x of the measured time.

The run is one of the quick compare's: MSDPN (1 stage) with ref-d at 72x96, batch 8, 256
training frames for 3 epochs and 200 test frames, on a synthetic store of the paper's 228x304
frames (so the loader resamples them, as it does for the cached synthetic dataset). Measure with::

    .venv/bin/python -m pytest packages/msdpn-bench/benchmarks/test_estimate_accuracy.py --benchmark-enable

``extra_info``: ``estimate_s``, ``measured_s``, ``ratio`` (estimate over measured), the CPU and
the date. In the ordinary suite it runs the example U-Net at 32x32 for one epoch of 8 frames: a
smoke test of the path, with no target.
"""

from __future__ import annotations

import time
from datetime import date
from pathlib import Path

import pytest
from msdpn_bench.config import build_config
from msdpn_bench.estimate import run_seconds
from msdpn_bench.evaluate import evaluate
from msdpn_bench.speed import cpu_name
from msdpn_bench.train import train
from msdpn_data.handle import DatasetHandle
from msdpn_data.scratch import make_store
from msdpn_data.synthetic import SynthConfig, write_synthetic

#: The quick compare's ref-d run, and the smoke test's.
RUN = ["model_args.msdpn.stages=1", "input_method=ref-d"]
SMOKE = ["model=example-unet", "data.size=[32, 32]", "optim.batch_size=4", "optim.epochs=1", "input_method=ref-d"]
TRAIN_FRAMES, TEST_FRAMES = 256, 200


def test_estimate_against_the_run(benchmark, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("MSDPN_CACHE", str(tmp_path / "cache"))  # the figures are measured now
    if benchmark.enabled:
        cfg = build_config("quick", overrides=RUN)
        store = tmp_path / "synthetic.h5"
        write_synthetic(SynthConfig(frames=TRAIN_FRAMES, test_frames=TEST_FRAMES, seed=3), store, progress=False)
    else:
        cfg = build_config("quick", overrides=SMOKE)
        store = make_store(tmp_path / "tiny.h5", frames=16, size=(32, 32))
    dataset = DatasetHandle(store)
    frames = dataset.split_sizes
    train_frames = min(frames["train"], cfg.data.max_train_frames or frames["train"])
    estimate = run_seconds(cfg, train_frames, frames["test"])
    measured: list[float] = []

    def run() -> None:
        start = time.perf_counter()
        result = train(cfg, dataset, tmp_path / "run", progress=False)
        evaluate(result.checkpoint, dataset, progress=False)
        measured.append(time.perf_counter() - start)

    benchmark.pedantic(run, rounds=1, iterations=1)
    ratio = estimate / measured[0]
    benchmark.extra_info.update({"estimate_s": round(estimate, 1), "measured_s": round(measured[0], 1),
                                 "ratio": round(ratio, 3), "cpu": cpu_name(), "date": date.today().isoformat()})
    assert estimate > 0 and ratio > 0
    if benchmark.enabled:
        assert 1 / 1.5 <= ratio <= 1.5, benchmark.extra_info
