"""The training step's variants against the fp32 eager step, interleaved in the same run:
bf16 autocast, channels-last (and ``torch.compile`` with ``MSDPN_BENCH_COMPILE=1``).

Each variant is a :class:`~msdpn_bench.train.Trainer` of the same model from the same seed, on the
same batch already in memory; the rounds take the variants in turn (one step each), so that a
slow spell of a shared machine slows all of them alike, and each variant's minimum and median step
are printed with their ratio to fp32's (above 1: faster). Measure with::

    .venv/bin/python -m pytest packages/msdpn-bench/benchmarks/test_step_variants.py --benchmark-enable -s

At 228x304 (``MSDPN_BENCH_SIZE``), batch ``MSDPN_BENCH_BATCH`` (default 4), the 2-stage MSDPN
with ref-d (``MSDPN_BENCH_MODEL``), on whatever device ``auto`` picks. In the suite (benchmarks
disabled) one step of each variant runs at 32x32, batch 2, with the example U-Net: a smoke test.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from msdpn_bench.config import build_config
from msdpn_bench.train import Trainer
from msdpn_data.catalog import open_dataset
from msdpn_data.testing.stores import make_store

SIZE = tuple(int(v) for v in os.environ.get("MSDPN_BENCH_SIZE", "228x304").split("x"))
BATCH = int(os.environ.get("MSDPN_BENCH_BATCH", "4"))
MODEL = os.environ.get("MSDPN_BENCH_MODEL", "msdpn")
VARIANTS = {"fp32": [], "bf16": ["amp=bf16"], "channels-last": ["channels_last=true"]}
if os.environ.get("MSDPN_BENCH_COMPILE") == "1":
    VARIANTS["compile"] = ["compile=true"]
#: Rounds measured, after warm-up ones (oneDNN primitives, autocast caches, compilation).
ROUNDS, WARMUP = 5, 2


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def test_step_variants(request: pytest.FixtureRequest, tmp_path: Path) -> None:
    options = request.config.getoption
    measuring = options("benchmark_enable") or not options("benchmark_disable")
    size, batch, model = (SIZE, BATCH, MODEL) if measuring else ((32, 32), 2, "example-unet")
    rounds, warmup = (ROUNDS, WARMUP) if measuring else (1, 0)
    store = make_store(tmp_path / "store.h5", frames=batch, size=size, splits=("train",))
    trainers, batches = {}, {}
    for name, sets in VARIANTS.items():
        cfg = build_config("paper", overrides=[f"model={model}", f"data.size=[{size[0]}, {size[1]}]",
                                               f"optim.batch_size={batch}", "weights=null",
                                               "data.num_workers=0", *sets])
        trainers[name] = Trainer(cfg, open_dataset(store), tmp_path / name, progress=False, echo=False)
        batches[name] = next(iter(trainers[name].loader()))
    times: dict[str, list[float]] = {name: [] for name in VARIANTS}
    for r in range(warmup + rounds):
        for name, trainer in trainers.items():
            _sync(trainer.ctx.device)
            start = time.perf_counter()
            trainer.train_step(batches[name])
            _sync(trainer.ctx.device)
            if r >= warmup:
                times[name].append(time.perf_counter() - start)
    base_min, base_median = min(times["fp32"]), float(np.median(times["fp32"]))
    device = next(iter(trainers.values())).ctx.device
    print(f"\n{model} at {size[0]}x{size[1]}, batch {batch}, {device}, {torch.get_num_threads()} threads")
    for name, t in times.items():
        best, median = min(t), float(np.median(t))
        print(f"{name}: {batch / best:.2f} samples/s, {base_min / best:.2f}x fp32 "
              f"(medians: {batch / median:.2f} samples/s, {base_median / median:.2f}x)")
        assert np.isfinite(best)
    for trainer in trainers.values():
        trainer.close()
