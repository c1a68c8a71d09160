"""What the node's tests share: a real roscore per test, where ROS 1 is installed."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from msdpn_ros.testing.processes import ros_unavailable, roscore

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
