"""What the node's tests share: a real roscore per test, where ROS 1 is installed."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import torch
from msdpn_test_helpers.ros.processes import ros_unavailable, roscore

#: Why the tests that need ROS 1 cannot run here (None: they can).
NO_ROS = ros_unavailable()


@pytest.fixture
def ros_master(tmp_path: Path) -> Iterator[dict[str, str]]:
    """A roscore of this test on a free port of 127.0.0.1; the environment of its processes
    (this process's own environment is not changed)."""
    if NO_ROS is not None:
        pytest.skip(f"ROS 1 is not installed: {NO_ROS}")
    with roscore(tmp_path / "ros") as env:
        yield env | {"OMP_NUM_THREADS": "1"}  # two cores shared with other jobs: no OpenMP spinning


@pytest.fixture(scope="module")
def one_thread() -> Iterator[None]:
    """torch on one thread in this process for a module, as the node and the client run here:
    two cores shared with other jobs, and OpenMP spinning against them costs more than the
    second thread gains."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
