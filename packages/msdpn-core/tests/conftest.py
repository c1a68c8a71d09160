"""Shared fixtures for msdpn-core's tests: a level camera + laser rig."""

from __future__ import annotations

import numpy as np
import pytest
from msdpn_core.camera import PinholeCamera
from msdpn_core.transform import RigidTransform


@pytest.fixture
def level_rig() -> tuple[PinholeCamera, RigidTransform]:
    """A 64x48 camera 0.1 m below a level laser, looking along the laser's x axis.

    The rotation maps the laser's axes (x forward, y left, z up) onto the camera's (x right,
    y down, z forward).
    """
    camera = PinholeCamera(fx=40.0, fy=40.0, cx=31.5, cy=23.5, width=64, height=48)
    level = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    return camera, RigidTransform(level, [0.0, -0.1, 0.0])
