"""A crafted rig file given to ``convert rosbag --rig``: one line, at once, and nothing written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from msdpn_data.testing import bags as fr

#: Six lines; the alias makes ``matrix`` a list that holds itself (reading it once never ended).
RECURSIVE_RIG = """\
msdpn_rig: 1
camera: {width: 64, height: 48, fx: 40.0, fy: 41.0, cx: 30.0, cy: 22.0}
laser_to_camera:
  matrix: &m [[1, 0, 0, 0], *m]
laser: {angle_min: -2.0, angle_increment: 0.01, beams: 271, range_min: 0.02, range_max: 20.0}
"""


def test_convert_refuses_a_recursive_rig_in_one_line(tmp_path: Path) -> None:
    spec = fr.BagSpec(scene=fr.Scene(frames=2), fmt="mcap", camera_info=False, tf_static=False)
    src = fr.write_bag(tmp_path / fr.bag_name(spec.fmt), spec)
    rig = tmp_path / "rig.yaml"
    rig.write_text(RECURSIVE_RIG)
    out = tmp_path / "out"
    out.mkdir()
    before = sorted(tmp_path.rglob("*"))
    result = subprocess.run(
        [sys.executable, "-m", "msdpn_data.cli", "convert", "rosbag", str(src), "--out", str(out / "r.h5"),
         "--preset", "kaist", "--rig", str(rig), "--no-progress"],
        capture_output=True, text=True, timeout=120,  # a hang guard: it used to run without end
    )
    assert result.returncode == 1, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert f"{rig}" in lines[0] and "[laser_to_camera.matrix]: a recursive YAML alias" in lines[0]
    assert sorted(tmp_path.rglob("*")) == before
