"""Training throughput per model: a full step (DataLoader + view + forward/backward/Adam)
against the model-only step on a batch already in memory, in the same run.

The difference between the two is the data path's share of a step. Measure with::

    .venv/bin/python -m pytest packages/msdpn-bench/benchmarks --benchmark-enable \
        --benchmark-group-by=param:name

At 228x304 (the paper's size; ``MSDPN_BENCH_SIZE=HxW`` to change it), batch
``MSDPN_BENCH_BATCH`` (default 4), ``ref-d`` input (the dearest view to render), on whatever
device ``auto`` picks. In the suite (benchmarks disabled) each case runs one step at 32x32,
batch 2, without workers: a smoke test of the code path, not a measurement.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import msdpn_models
import pytest
from msdpn_bench.config import build_config
from msdpn_bench.train import Trainer
from msdpn_data.catalog import open_dataset
from msdpn_data.testing.stores import make_store

SIZE = tuple(int(v) for v in os.environ.get("MSDPN_BENCH_SIZE", "228x304").split("x"))
SMOKE = (32, 32)
BATCH = int(os.environ.get("MSDPN_BENCH_BATCH", "4"))


@pytest.fixture(scope="module")
def stores(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[int, int], Path]:
    root = tmp_path_factory.mktemp("bench")
    return {size: make_store(root / f"{size[0]}x{size[1]}.h5", frames=6 * BATCH, size=size,
                             splits=("train",)) for size in {SIZE, SMOKE}}


_TRAINERS: dict = {}


def _batches(trainer: Trainer) -> Iterator[dict]:
    while True:
        trainer.sampler.set_epoch(trainer.epoch)
        yield from trainer.loader()
        trainer.epoch += 1


@pytest.mark.parametrize("part", ["loader+step", "step"])
@pytest.mark.parametrize("name", msdpn_models.list_models())
def test_train_step(benchmark, stores: dict, tmp_path: Path, name: str, part: str) -> None:  # type: ignore[no-untyped-def]
    smoke = benchmark.disabled
    size, batch = (SMOKE, 2) if smoke else (SIZE, BATCH)
    extra = ["data.num_workers=0"] if smoke else []
    cfg = build_config("paper", overrides=[f"model={name}", f"data.size=[{size[0]}, {size[1]}]",
                                           f"optim.batch_size={batch}", "data.augment=true", "weights=null", *extra])
    key = (name, size)
    if key not in _TRAINERS:  # one model per name for both parts: building one costs seconds
        _TRAINERS.clear()
        trainer = Trainer(cfg, open_dataset(stores[size]), tmp_path / "run", progress=False)
        trainer.net.train()
        batches = _batches(trainer)
        first = next(batches)
        if not smoke:
            trainer.train_step(first)  # warm-up: allocator, oneDNN primitives, loader workers
        _TRAINERS[key] = (trainer, batches, first)
    trainer, batches, first = _TRAINERS[key]
    step = (lambda: trainer.train_step(first)) if part == "step" else (lambda: trainer.train_step(next(batches)))
    benchmark.pedantic(step, rounds=1 if smoke else 3, iterations=1)
    benchmark.group = name
    benchmark.extra_info.update(size=list(size), batch=batch, device=str(trainer.ctx.device))
    if benchmark.stats is not None:
        benchmark.extra_info["samples_per_s"] = BATCH / benchmark.stats.stats.mean
