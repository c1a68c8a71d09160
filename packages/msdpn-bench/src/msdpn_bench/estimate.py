"""How long a run will take on this machine, before it runs (``--dry-run``).

The estimate counts the run's multiply-accumulates (the paper's FLOPs, :mod:`msdpn_bench.profile`)
and divides by the device's own matmul rate, measured here in a fraction of a second, times the
share of it a training step reaches (:data:`STEP_EFFICIENCY`). A training step costs about three
forward passes (forward, and a backward of twice the work); evaluation one per test frame. It is
an order of magnitude to plan with, not a promise: ``msdpn-bench profile --speed`` measures.
"""

from __future__ import annotations

import functools
import time

import torch

from msdpn_bench.config import RunConfig
from msdpn_bench.distributed import pick_device
from msdpn_bench.profile import profile

#: The share of the matmul rate a training step of these networks reaches (CPU, fp32, measured
#: with the benchmarks in packages/msdpn-models/benchmarks: 35-60%).
STEP_EFFICIENCY = 0.4


@functools.cache
def matmul_rate(device: str = "cpu", dtype: torch.dtype = torch.float32) -> float:
    """Multiply-accumulates per second of a square ``dtype`` matmul on ``device`` (best of 3):
    1024^3 on a CPU; 8192^3, ten back to back, on a GPU, where a smaller one is bound by the
    kernel's launch rather than by the tensor cores."""
    dev = torch.device(device)
    n, repeat = (8192, 10) if dev.type == "cuda" else (1024, 1)
    a, b = torch.rand(n, n, device=dev, dtype=dtype), torch.rand(n, n, device=dev, dtype=dtype)
    best = float("inf")
    for _ in range(4):  # the first warms up
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        start = time.perf_counter()
        for _ in range(repeat):
            torch.mm(a, b)
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        best = min(best, time.perf_counter() - start)
    return repeat * n**3 / best


def run_seconds(cfg: RunConfig, train_frames: int, eval_frames: int, evaluations: int = 1) -> float:
    """Seconds to train ``cfg`` on ``train_frames`` frames and evaluate it ``evaluations`` times
    on ``eval_frames``, on the device the run would use, at the matmul rate of the precision its
    steps autocast to (:func:`~msdpn_bench.train.amp_mode`)."""
    from msdpn_bench.train import amp_mode

    device = pick_device(cfg.device)
    macs = profile(cfg.model, cfg.size, cfg.input_method, cfg.builder_args).macs
    steps = cfg.optim.epochs * (train_frames // cfg.optim.batch_size)
    work = 3 * macs * cfg.optim.batch_size * steps + macs * eval_frames * evaluations
    dtype = amp_mode(cfg.amp, device)[0] or torch.float32
    return work / (matmul_rate(str(device), dtype) * STEP_EFFICIENCY)
