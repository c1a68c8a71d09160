"""Debian's ROS 1 packages seen from the venv: appended after it, never shadowing it.

Each check runs a fresh interpreter of the venv, as the node's console script starts one.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from msdpn_ros.system import APT_INSTALL, DEBIAN_DIST_PACKAGES
from msdpn_test_helpers.ros.processes import ros_unavailable

NO_ROS = ros_unavailable()


def python(code: str) -> dict:
    """Run ``code`` in a fresh interpreter of this venv; it prints one JSON object."""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_folder_is_searched_only_for_what_the_venv_lacks(tmp_path: Path) -> None:
    dist = tmp_path / "dist-packages"
    (dist / "rospy").mkdir(parents=True)  # what marks a folder of ROS 1's packages
    (dist / "rospy" / "__init__.py").write_text("")
    (dist / "numpy").mkdir()  # an old numpy of the system's: must not shadow the venv's
    (dist / "numpy" / "__init__.py").write_text("raise ImportError('the system numpy was imported')\n")
    (dist / "only_here").mkdir()
    (dist / "only_here" / "__init__.py").write_text("")
    (dist / "only_here" / "sub.py").write_text("VALUE = 7\n")
    got = python(f"""
import json, sys
from msdpn_ros.system import add_debian_fallback
before = list(sys.path)
finder = add_debian_fallback({str(dist)!r})
assert add_debian_fallback({str(dist)!r}) is finder  # once
assert add_debian_fallback({str(tmp_path)!r}) is None  # no rospy there: nothing added
import numpy, only_here.sub
print(json.dumps({{"numpy": numpy.__file__, "sub": only_here.sub.__file__, "value": only_here.sub.VALUE,
                  "path_unchanged": sys.path == before, "last": sys.meta_path[-1] is finder}}))
""")
    assert got["numpy"] == np.__file__  # the venv's
    assert got["sub"] == str(dist / "only_here" / "sub.py") and got["value"] == 7
    assert got["path_unchanged"] and got["last"]


def test_missing_ros_says_how_to_install_it(tmp_path: Path) -> None:
    got = python(f"""
import json, sys
import msdpn_ros.system as s
sys.meta_path[:] = [f for f in sys.meta_path if not isinstance(f, s.DistPackagesFinder)]
for name in [m for m in sys.modules if m.split(".")[0] in ("rospy", "sensor_msgs", "tf2_ros")]:
    del sys.modules[name]
s.DEBIAN_DIST_PACKAGES = {str(tmp_path)!r}
print(json.dumps({{"why": s.missing_ros()}}))
""")
    assert got["why"].startswith("ROS 1's rospy does not import (No module named 'rospy')")
    assert got["why"].endswith(f"install them from Debian: {APT_INSTALL}")


@pytest.mark.skipif(NO_ROS is not None, reason=f"ROS 1 is not installed: {NO_ROS}")
def test_debian_ros_is_visible_from_the_venv() -> None:
    got = python("""
import importlib.metadata, json, sys
import numpy, rospy, sensor_msgs.msg, tf2_ros, yaml
names = {(d.metadata["Name"] or "").lower() for d in importlib.metadata.distributions()}
print(json.dumps({"numpy": numpy.__file__, "yaml": yaml.__file__, "rospy": rospy.__file__,
                  "tf2_ros": tf2_ros.__file__, "in_path": any("dist-packages" in p for p in sys.path),
                  "rospy_dist": "rospy" in names, "numpy_dist": "numpy" in names}))
""")
    assert got["numpy"] == np.__file__ and got["yaml"].startswith(sys.prefix)  # the venv's own
    assert got["rospy"].startswith(DEBIAN_DIST_PACKAGES) and got["tf2_ros"].startswith(DEBIAN_DIST_PACKAGES)
    # sys.path and so pip and importlib.metadata see the venv's distributions only
    assert not got["in_path"] and not got["rospy_dist"] and got["numpy_dist"]


def test_help_lists_every_flag() -> None:
    proc = subprocess.run([str(Path(sys.executable).with_name("msdpn-ros")), "--help"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for flag in ("--checkpoint", "--onnx", "--rig", "--image-topic", "--scan-topic", "--camera-info-topic",
                 "--slop", "--device", "--preview"):
        assert flag in proc.stdout


def test_ci_and_the_docs_install_what_the_node_asks_for() -> None:
    root = Path(__file__).resolve().parents[3]
    packages = APT_INSTALL.split("install -y ", 1)[1]
    ci = (root / ".ci" / "run").read_text()
    assert f'ROS_DEBS="{packages}"' in ci and "apt-get install" in ci
    assert APT_INSTALL in (root / "docs" / "ros-node.md").read_text()
