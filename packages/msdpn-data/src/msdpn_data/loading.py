"""Setting up a process that loads samples: a DataLoader worker, or the main process with
``num_workers=0``.

Two settings pay for themselves in such a process:

- OpenCV on one thread: the workers are the parallelism, and OpenCV's own pool would compete
  with them for the same cores. ``setNumThreads(0)`` (run in the calling thread), not ``1``:
  in a worker forked from a process whose OpenCV pool has started (any earlier resize or
  blur on a multi-core machine), OpenCV's pthreads backend hangs for ever in
  ``setNumThreads(1)``, and the training with it; ``0`` does not touch the pool.
- glibc's malloc keeps freed memory for reuse. A batch of 16 samples at 228x304 is about 30 MB
  of fresh arrays; by default glibc hands that back to the kernel when the batch is freed, so
  every batch page-faults it in again. On the development VM a fault costs 2.4 us, about 280 per
  sample: a quarter of the view's time (``benchmarks/bench_views.py``). The thresholds raised
  here are glibc's documented ``mallopt`` knobs; elsewhere (macOS, musl) nothing changes.

The training and evaluating process calls :func:`keep_freed_memory` too, whatever loads its
samples. A training step frees and reallocates the same activation and gradient buffers, tens of
MB each. Under glibc's defaults, every buffer above its 32 MiB mmap threshold, and every freed
heap top above its trim threshold, went back to the kernel. A 2-stage MSDPN step at 228x304,
batch 4, then faulted 135,000-163,000 pages per step; kept, 1,500-3,700. The step ran 1.06-1.08x
as fast, at 0.62 of the matmul rate instead of 0.56-0.59
(``packages/msdpn-bench/benchmarks/test_step_heap.py``), for 4% more peak memory.
"""

from __future__ import annotations

import ctypes
import ctypes.util

import cv2

#: mallopt parameters (malloc.h) and the values set. Allocations below the first threshold
#: glibc accepts come from the heap: mallopt(3) documents 32 MiB as the limit, glibc 2.36 accepts
#: 1 GiB, which also covers a training step's 35 MB maps. Up to 2 GiB of free heap is kept.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLDS, _TRIM_THRESHOLD = (1 << 30, 32 << 20), (1 << 31) - 1


def prepare_loader_process(worker_id: int | None = None) -> None:
    """Configure this process for loading samples; usable as a DataLoader ``worker_init_fn``.

    Args:
        worker_id: the DataLoader worker's number (unused; the argument ``worker_init_fn`` gets).
    """
    cv2.setNumThreads(0)  # not 1: see the module docstring
    keep_freed_memory()


def keep_freed_memory() -> bool:
    """Ask glibc's malloc to keep freed memory for reuse (see the module docstring).

    Returns:
        Whether the C library took the settings (False where it is not glibc).
    """
    name = ctypes.util.find_library("c")
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    # the mmap threshold first: setting either one turns glibc's dynamic thresholds off
    if not any(mallopt(_M_MMAP_THRESHOLD, size) for size in _MMAP_THRESHOLDS):
        return False
    return bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_THRESHOLD))
