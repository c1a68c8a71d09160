"""The loader-process setup, in a fresh interpreter: it changes process-wide settings."""

from __future__ import annotations

import subprocess
import sys

import pytest

CHECK = """
import ctypes, ctypes.util, cv2, numpy as np, resource
from msdpn_data.loading import keep_freed_memory, prepare_loader_process

def faults(rounds):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(rounds):
        batch = [np.ones(2 << 20, np.uint8) for _ in range(8)]  # 16 MiB of fresh arrays
        del batch
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

faults(2)
default = faults(20)
prepare_loader_process(0)
faults(2)
kept = faults(20)
print(cv2.getNumThreads(), default, kept)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc")
def test_a_loader_process_reuses_freed_memory_and_runs_opencv_on_one_thread() -> None:
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, check=True)
    threads, default, kept = (int(x) for x in out.stdout.split())
    assert threads == 1
    # By default every 16 MiB batch is faulted in afresh (4096 pages); kept, it is reused.
    assert default > 20 * 2000 and kept < default // 20
