"""The loader-process setup, in a fresh interpreter: it changes process-wide settings."""

from __future__ import annotations

import platform
import subprocess
import sys

import pytest

CHECK = """
import cv2, numpy as np, resource
from msdpn_data.loading import keep_freed_memory, prepare_loader_process
from msdpn_test_helpers.heap import heap_mib

def faults(rounds):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(rounds):
        batch = [np.ones(2 << 20, np.uint8) for _ in range(8)]  # 16 MiB of fresh arrays
        del batch
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

def step_heap():  # a training step's pattern: 10 buffers of 40 MB, all freed at the end
    buffers = [np.ones(40 << 20, np.uint8) for _ in range(10)]
    mapped, _ = heap_mib()
    del buffers
    return mapped, heap_mib()[1]  # the heap kept after the frees

faults(2)
default = faults(20)
step_default = step_heap()
prepare_loader_process(0)
faults(2)
kept = faults(20)
step_kept = step_heap()
print(cv2.getNumThreads(), default, kept, *step_default, *step_kept)
"""


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's malloc")
def test_a_loader_process_reuses_freed_memory_and_runs_opencv_on_one_thread() -> None:
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, check=True)
    threads, default, kept, *heap = (int(x) for x in out.stdout.split())
    (mapped_default, _), (mapped_kept, kept_heap) = heap[:2], heap[2:]
    assert threads == 1
    # By default every 16 MiB batch is faulted in afresh (4096 pages); kept, it is reused.
    assert default > 20 * 2000 and kept < default // 20
    # A training step's 40 MB buffers: above glibc's largest default mmap threshold, each was
    # mapped and unmapped; kept, they come from the heap, and the 400 MB freed at once stay in it.
    assert mapped_default >= 400 and mapped_kept < 40 and kept_heap >= 400


FORKED = """
import multiprocessing, sys, cv2, numpy as np
from msdpn_data.loading import prepare_loader_process

cv2.setNumThreads(2)
image = np.random.default_rng(0).random((1500, 1500), dtype=np.float32)
for _ in range(5):  # starts OpenCV's thread pool in this, the parent, process
    cv2.resize(image, (700, 700), interpolation=cv2.INTER_AREA)

def worker():
    prepare_loader_process(0)
    cv2.resize(image, (700, 700), interpolation=cv2.INTER_AREA)
    sys.exit(0 if cv2.getNumThreads() == 1 else 3)

child = multiprocessing.get_context("fork").Process(target=worker)
child.start()
child.join(30)
if child.is_alive():
    child.kill()
    print("hung")
else:
    print(child.exitcode)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork and OpenCV's pthreads pool")
def test_a_worker_forked_after_opencv_ran_in_threads_does_not_hang() -> None:
    # DataLoader workers are forked; with setNumThreads(1) this child hung for ever
    out = subprocess.run([sys.executable, "-c", FORKED], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == "0"
