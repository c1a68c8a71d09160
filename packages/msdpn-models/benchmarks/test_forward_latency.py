"""Forward latency of every built-in model at 228x304, batch 1, CPU eager, inference_mode.

Besides the latency, each benchmark records in ``extra_info`` the achieved GFLOP/s and its
ratio to a 2048^3 fp32 matmul timed before every round of the same benchmark (the practical
peak of this CPU, see ``conftest.py``):

- ``gflops`` / ``ratio``: 2 x the model's MACs as the papers count them (``profile_model``:
  dense convolutions over un-pooled maps) per second.
- ``executed_gflops`` / ``executed_ratio``: the same for the MACs the forward pass really
  executes (it skips the zeros of un-pooled maps, :func:`msdpn_models.blocks.unpool_conv`), i.e.
  how well the hardware is used. The target for msdpn (2 stages) is 0.70 or more.

Measure with::

    pytest packages/msdpn-models/benchmarks/test_forward_latency.py --benchmark-enable

In the ordinary suite (``--benchmark-disable``) each runs once as a smoke test.
"""

from __future__ import annotations

import pytest
import torch
from msdpn_models.architectures import BUILTIN_MODELS
from msdpn_models.complexity import executed_macs, profile_model

SIZE = (228, 304)
BUILDERS = {name: builder for name, builder, _ in BUILTIN_MODELS}


@pytest.mark.parametrize("name", list(BUILDERS))
def test_forward_latency(benchmark, matmul_peak, name: str) -> None:  # type: ignore[no-untyped-def]
    model = BUILDERS[name]().eval()
    rgb = torch.rand(1, 3, *SIZE)
    depth = None if model.input_method == "rgb" else torch.rand(1, 1, *SIZE) * 10

    def forward() -> torch.Tensor:
        with torch.inference_mode():
            return model(rgb, depth)

    # the warm-up round fills the allocator, oneDNN's primitive caches and the packed weights
    out = benchmark.pedantic(forward, setup=matmul_peak.sample, rounds=5, warmup_rounds=1)
    assert tuple(out.shape) == (1, 1, *SIZE) and torch.isfinite(out).all()
    if benchmark.enabled:
        with torch.device("meta"):
            counted = BUILDERS[name]()
            macs, executed = profile_model(counted, SIZE).macs, executed_macs(counted, SIZE)
        seconds, peak = benchmark.stats.stats.min, matmul_peak.gflops
        nominal, real = 2 * macs / seconds / 1e9, 2 * executed / seconds / 1e9
        benchmark.extra_info.update(
            macs=macs, executed_macs=executed, gflops=round(nominal, 1),
            executed_gflops=round(real, 1), matmul_gflops=round(peak, 1),
            ratio=round(nominal / peak, 3), executed_ratio=round(real / peak, 3),
            threads=torch.get_num_threads(),
        )  # fmt: skip
