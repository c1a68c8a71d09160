"""The suite's workers share the machine's cores (pytest-xdist, pyproject.toml's addopts): each
runs torch, and OpenMP in the commands it starts, on its share, since threads spinning against
another worker's cost more than they gain."""

from __future__ import annotations

import os

import pytest


def pytest_configure(config: pytest.Config) -> None:
    workers = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if workers is None:
        return
    share = max(1, (os.cpu_count() or 1) // int(workers))
    os.environ.setdefault("OMP_NUM_THREADS", str(share))
    import torch

    torch.set_num_threads(share)
