"""The suite's workers share the machine's cores (pytest-xdist, pyproject.toml's addopts): each
runs torch, and OpenMP in the commands it starts, on its share, since threads spinning against
another worker's cost more than they gain. Tests marked ``slow`` (20 s and more on 2 cores) run
first, so that no worker is left with one of them while the others have finished."""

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


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    # a stable sort: the same order on every worker, as xdist requires
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
