"""msdpn_data.ros.rig: the rig rules convert rosbag, predict --bag and the node share, on their own
(each path runs them end to end in its own tests)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from msdpn_core.calibration import LaserSpec, Rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.errors import CalibrationError
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform
from msdpn_data.ros import rig as rr

CAM = PinholeCamera(fx=40.0, fy=41.0, cx=31.5, cy=23.5, width=64, height=48)


def test_a_rig_file_must_match_the_frames() -> None:
    rig = Rig(CAM, RigidTransform.identity(), LaserSpec(-1.0, 0.01, 201, 0.02, 20.0))
    rr.check_rig_file(rig, Path("rig.yaml"), (48, 64), 201, "/img images", "/scan scans")
    rr.check_rig_file(rig, Path("rig.yaml"), (48, 64), 0, "/img images", "/scan scans")  # no beams: no word
    with pytest.raises(CalibrationError, match=r"^rig.yaml \[camera\]: camera is 48x64 but /img images are "
                                               r"60x80 \(HxW\)$"):
        rr.check_rig_file(rig, Path("rig.yaml"), (60, 80), 201, "/img images", "/scan scans")
    with pytest.raises(CalibrationError, match=r"^rig.yaml \[laser.beams\]: laser has 201 beams but /scan scans "
                                               r"have 271$"):
        rr.check_rig_file(rig, Path("rig.yaml"), (48, 64), 271, "/img images", "/scan scans")


def test_camera_info_and_gravity() -> None:
    info = SimpleNamespace(width=64, height=48, distortion_model="plumb_bob", K=tuple(CAM.K.reshape(-1)),
                           D=(0.0,) * 5)
    camera, dist, note = rr.camera_from_info(info, "/info", (48, 64), "/img images")
    np.testing.assert_allclose(camera.K, CAM.K)
    assert dist == {"model": "plumb_bob", "D": [0.0] * 5} and note is None
    info.D = (0.1, -0.05, 0.0, 0.0, 0.0)
    _, _, note = rr.camera_from_info(info, "/info", (48, 64), "/img images")
    assert note is not None and note.startswith("/info has plumb_bob distortion D = [ 0.1  -0.05")
    assert note.endswith("not applied: use rectified images (image_rect) if it is not negligible")
    with pytest.raises(CalibrationError, match=r"^b.bag \[/info\]: camera is 48x64 but /img images are 96x128"):
        rr.camera_from_info(info, "/info", (96, 128), "/img images", where="b.bag [/info]")
    # gravity: the base's -z in the laser frame; a laser pitched 90 degrees about y sees it along +x
    assert rr.gravity_from_base(None) == (0.0, 0.0, -1.0)
    pitched = RigidTransform(np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]), [0.1, 0.0, 0.3])
    np.testing.assert_allclose(rr.gravity_from_base(pitched), (1.0, 0.0, 0.0), atol=1e-12)
    scan = LaserScan(np.ones(5, np.float32), -0.2, 0.1, 0.02, 20.0)
    rig = rr.rig_from_tf(camera, pitched, rr.gravity_from_base(pitched), scan)
    assert rig.laser.beams == 5 and rig.camera is camera
    np.testing.assert_allclose(rig.gravity, (1.0, 0.0, 0.0), atol=1e-12)
