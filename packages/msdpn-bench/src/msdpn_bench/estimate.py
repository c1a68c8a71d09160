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
def matmul_rate(device: str = "cpu") -> float:
    """Multiply-accumulates per second of a 1024^3 fp32 matmul on ``device`` (best of 3)."""
    dev = torch.device(device)
    n = 1024
    a, b = torch.rand(n, n, device=dev), torch.rand(n, n, device=dev)
    best = float("inf")
    for _ in range(4):  # the first warms up
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        start = time.perf_counter()
        torch.mm(a, b)
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)
        best = min(best, time.perf_counter() - start)
    return n**3 / best


def run_seconds(cfg: RunConfig, train_frames: int, eval_frames: int, evaluations: int = 1) -> float:
    """Seconds to train ``cfg`` on ``train_frames`` frames and evaluate it ``evaluations`` times
    on ``eval_frames``, on the device the run would use."""
    device = str(pick_device(cfg.device))
    macs = profile(cfg.model, cfg.size, cfg.input_method, cfg.builder_args).macs
    steps = cfg.optim.epochs * (train_frames // cfg.optim.batch_size)
    work = 3 * macs * cfg.optim.batch_size * steps + macs * eval_frames * evaluations
    return work / (matmul_rate(device) * STEP_EFFICIENCY)
