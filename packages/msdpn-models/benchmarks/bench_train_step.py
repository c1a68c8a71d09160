"""One CPU training step of every built-in model: forward, masked L1, backward, Adam.

228x304, batch 4, the model's default input method, a batch already in memory (no data path:
``packages/msdpn-bench/benchmarks`` times that), ``torch.optim.Adam`` with its defaults as
msdpn-bench trains. As msdpn-bench's trainer does, the process keeps freed memory for the next
step (:func:`msdpn_data.loading.keep_freed_memory`; glibc's defaults, about 1.06-1.08x slower, are
measured against it by ``packages/msdpn-bench/benchmarks/test_step_heap.py``). ``extra_info``:

- ``ratio``: the step's GFLOP/s over a 2048^3 fp32 matmul's, timed before every round of the same
  benchmark (``conftest.py``). A step counts 3x the forward's executed MACs (the forward, the
  input gradients and the weight gradients), 2 flops each. The target for msdpn (2 stages) is 0.60
  or more.
- ``samples_per_s``: batch / best step time.

Measure with::

    pytest packages/msdpn-models/benchmarks/bench_train_step.py --benchmark-enable

In the ordinary suite each model runs one step at 64x80, batch 2: a smoke test of the path.
"""

from __future__ import annotations

import math

import pytest
import torch
from msdpn_data.loading import keep_freed_memory
from msdpn_models.architectures import BUILTIN_MODELS
from msdpn_models.complexity import executed_macs
from msdpn_models.losses import masked_l1

SIZE, BATCH = (228, 304), 4
SMOKE_SIZE, SMOKE_BATCH = (64, 80), 2
BUILDERS = {name: builder for name, builder, _ in BUILTIN_MODELS}


@pytest.mark.parametrize("name", list(BUILDERS))
def test_train_step(benchmark, matmul_peak, name: str) -> None:  # type: ignore[no-untyped-def]
    size, batch = (SIZE, BATCH) if benchmark.enabled else (SMOKE_SIZE, SMOKE_BATCH)
    keep_freed_memory()
    gen = torch.Generator().manual_seed(0)
    model = BUILDERS[name]().train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    rgb = torch.rand(batch, 3, *size, generator=gen)
    hits = torch.rand(batch, 1, *size, generator=gen) < 0.05  # a sparse depth input, metres
    depth = (
        None if model.input_method == "rgb" else hits * 10 * torch.rand(hits.shape, generator=gen)
    )
    gt = 10 * torch.rand(batch, 1, *size, generator=gen)

    def step() -> float:
        optimizer.zero_grad(set_to_none=True)
        loss = masked_l1(model(rgb, depth), gt)
        loss.backward()
        optimizer.step()
        return loss.item()

    # the warm-up round allocates Adam's state and fills oneDNN's primitive caches
    loss = benchmark.pedantic(step, setup=matmul_peak.sample, rounds=3, warmup_rounds=1)
    assert math.isfinite(loss)
    if benchmark.enabled:
        with torch.device("meta"):
            macs = executed_macs(BUILDERS[name](), size) * batch
        seconds, peak = benchmark.stats.stats.min, matmul_peak.gflops
        gflops = 3 * 2 * macs / seconds / 1e9
        benchmark.extra_info.update(
            executed_macs=macs, gflops=round(gflops, 1), matmul_gflops=round(peak, 1),
            ratio=round(gflops / peak, 3), samples_per_s=round(batch / seconds, 2),
            batch=batch, threads=torch.get_num_threads(),
        )  # fmt: skip
