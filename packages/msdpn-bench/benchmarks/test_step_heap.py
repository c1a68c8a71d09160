"""The CPU training step with glibc's default heap and with :func:`msdpn_data.loading.keep_freed_memory`.

The 2-stage MSDPN step of ``packages/msdpn-models/benchmarks/bench_train_step.py`` (228x304, batch 4, Adam, masked L1), as
``msdpn-bench train`` runs it on a CPU. The setting is process-wide and cannot be undone, so
each variant runs in a fresh child process: default, kept, default, kept. Each child runs 2
warm-up steps, then times 3 steps and a 2048^3 matmul between them. ``extra_info`` per variant:

- ``step_s``: best step time, seconds.
- ``ratio``: the step's GFLOP/s over the child's matmul rate, the ratio of ``packages/msdpn-models/benchmarks/bench_train_step.py``
  (3x the forward's executed MACs). The target for the kept heap is 0.60 or more.
- ``faults_per_step``: minor page faults per step.

``kept_speedup`` is the default variant's best step time over the kept variant's.

Measure with::

    pytest packages/msdpn-bench/benchmarks/test_step_heap.py --benchmark-enable

In the ordinary suite both children run one step at 64x80, batch 2: a smoke test.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys

import pytest

SIZE, BATCH, STEPS = (228, 304), 4, 3
SMOKE_SIZE, SMOKE_BATCH, SMOKE_STEPS = (64, 80), 2, 1


def child(keep: bool, size: tuple[int, int], batch: int, steps: int) -> dict[str, float]:
    """One variant in this process: the step's best time, matmul ratio and faults per step."""
    import resource
    import time

    import torch
    from msdpn_data.loading import keep_freed_memory
    from msdpn_models import create_model
    from msdpn_models.complexity import executed_macs
    from msdpn_models.losses import masked_l1

    kept = keep_freed_memory() if keep else False
    torch.manual_seed(0)
    model = create_model("msdpn").train()
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    gen = torch.Generator().manual_seed(0)
    rgb = torch.rand(batch, 3, *size, generator=gen)
    depth = (torch.rand(batch, 1, *size, generator=gen) < 0.05) * 10 * torch.rand(batch, 1, *size, generator=gen)
    gt = 10 * torch.rand(batch, 1, *size, generator=gen)
    a, b = torch.rand(2048, 2048), torch.rand(2048, 2048)

    def step() -> None:
        optimizer.zero_grad(set_to_none=True)
        masked_l1(model(rgb, depth), gt).backward()
        optimizer.step()

    for _ in range(2):  # Adam's state, oneDNN's caches, the heap grown to a step's peak
        step()
    best, matmul = float("inf"), float("inf")
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(steps):
        start = time.perf_counter()
        step()
        best = min(best, time.perf_counter() - start)
        start = time.perf_counter()
        torch.mm(a, b)
        matmul = min(matmul, time.perf_counter() - start)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults  # the matmuls' are few
    with torch.device("meta"):
        macs = executed_macs(create_model("msdpn"), size) * batch
    return {"kept": kept, "step_s": best, "ratio": (3 * 2 * macs / best) / (2 * 2048**3 / matmul),
            "faults_per_step": faults / steps}  # fmt: skip


def run_child(keep: bool, size: tuple[int, int], batch: int, steps: int) -> dict[str, float]:
    args = json.dumps([keep, list(size), batch, steps])
    done = subprocess.run([sys.executable, __file__, args], capture_output=True, text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="tunes glibc's malloc")
def test_kept_heap_against_default(benchmark) -> None:  # type: ignore[no-untyped-def]
    size, batch, steps = (SIZE, BATCH, STEPS) if benchmark.enabled else (SMOKE_SIZE, SMOKE_BATCH, SMOKE_STEPS)
    runs: dict[bool, list[dict[str, float]]] = {False: [], True: []}

    def both() -> None:
        for keep in (False, True):
            runs[keep].append(run_child(keep, size, batch, steps))

    benchmark.pedantic(both, rounds=2 if benchmark.enabled else 1, iterations=1)
    assert all(r["kept"] for r in runs[True]) and not any(r["kept"] for r in runs[False])
    if benchmark.enabled:
        best = {keep: min(r["step_s"] for r in rs) for keep, rs in runs.items()}
        for keep, name in ((False, "default"), (True, "kept")):
            benchmark.extra_info[name] = {
                "step_s": round(best[keep], 3),
                "ratio": [round(r["ratio"], 3) for r in runs[keep]],
                "faults_per_step": [round(r["faults_per_step"]) for r in runs[keep]],
            }
        benchmark.extra_info["kept_speedup"] = round(best[False] / best[True], 3)


if __name__ == "__main__":
    keep, size, batch, steps = json.loads(sys.argv[1])
    print(json.dumps(child(keep, tuple(size), batch, steps)))
