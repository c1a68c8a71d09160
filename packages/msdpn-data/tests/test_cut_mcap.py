"""A recording cut off mid-write: ``convert rosbag`` reads an MCAP without its summary and footer
up to its last complete chunk, says so in one line and converts every complete frame, which are
the uncut recording's first frames; ``--strict`` refuses it. The MCAPs are written by rosbags
(1 MiB chunks) from the shared real Hokuyo recording and from a robot bag, then cut."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_core.calibration import LaserSpec, Rig, write_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.transform import RigidTransform
from msdpn_data.cli import main
from msdpn_data.ros.cut_mcap import is_cut
from msdpn_data.store import open_store
from msdpn_data.testing import bags as fr
from msdpn_test_helpers.real import shared_data_dir

_SHARED = shared_data_dir(Path(__file__))
CUT_LINE = re.compile(r"cut off mid-write \(no MCAP summary or footer\): read its (\d+) complete messages, "
                      r"up to its last complete chunk")


def convert(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, ["convert", "rosbag", *args, "--no-progress"])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.output


def mcap_file(bag: Path) -> Path:
    """The storage file of a bare .mcap or of a ROS 2 bag folder."""
    return bag if bag.is_file() else next(bag.glob("*.mcap"))


def cut(bag: Path, fraction: float) -> None:
    """Cut the bag's MCAP file to ``fraction`` of its bytes, as a recorder that lost power leaves it."""
    f = mcap_file(bag)
    data = f.read_bytes()
    f.write_bytes(data[: int(len(data) * fraction)])
    assert is_cut(f)


def frames(store_path: Path) -> list[tuple]:
    with open_store(store_path) as store:
        return [(f.key, f.timestamp, f.rgb, f.depth, f.scan.ranges) for f in store]


def check_cut_conversion(bag: Path, given: Path, tmp: Path, *flags: str) -> None:
    """Convert ``bag`` whole, cut it, convert ``given`` (the cut bag, or its .mcap): the complete
    frames and exactly those, the uncut conversion's first ones; ``--strict`` refuses the cut bag."""
    code, text = convert(str(bag), "--out", str(tmp / "whole.h5"), *flags)
    assert code == 0, text
    whole = frames(tmp / "whole.h5")
    cut(bag, 0.6)
    code, text = convert(str(given), "--out", str(tmp / "cut.h5"), *flags)
    assert code == 0, text
    (line,) = [x for x in text.splitlines() if "cut off mid-write" in x]  # said once, in one line
    assert line.strip().startswith(f"{bag}: "), line  # the bag, however it was given
    got = frames(tmp / "cut.h5")
    assert 0 < len(got) < len(whole), (len(got), len(whole))
    assert f"frames written: {len(got)}" in text
    for a, b in zip(got, whole, strict=False):
        assert a[:2] == b[:2]
        for x, y in zip(a[2:], b[2:], strict=True):
            np.testing.assert_array_equal(x, y)
    # the messages read: those of the complete chunks, as the stream reader found them
    n = int(CUT_LINE.search(line).group(1))
    assert n >= 2 * len(got)
    code, text = convert(str(given), "--out", str(tmp / "strict.h5"), "--strict", *flags)
    assert code == 1 and len(text.strip().splitlines()) == 1, text
    assert "cut short or damaged" in text and "--strict refuses it" in text and f"its {n} complete messages" in text
    assert not (tmp / "strict.h5").exists()


@pytest.mark.skipif(_SHARED is None, reason="no shared real data folder (../shared/data)")
@pytest.mark.parametrize("fmt", ["mcap-file", "mcap"])
def test_a_cut_mcap_of_the_real_recording_gives_its_complete_frames(tmp_path: Path, fmt: str) -> None:
    scene = fr.Scene(width=128, height=96)  # 243 images and scans: about ten chunks
    bag = tmp_path / f"real-{fr.bag_name(fmt)}"
    scans = fr.bag_around_real_scans(bag, _SHARED / fr.REAL_HOKUYO, scene, fmt=fmt)
    first = scans[0]
    rig = tmp_path / "rig.yaml"
    cam = PinholeCamera(fx=80.0, fy=82.0, cx=63.5, cy=48.0, width=scene.width, height=scene.height)
    laser = LaserSpec(first.angle_min, first.angle_increment, len(first.ranges), first.range_min, first.range_max)
    write_rig(rig, Rig(cam, RigidTransform.from_matrix(fr.laser_to_optical()), laser))
    check_cut_conversion(bag, bag, tmp_path, "--rig", str(rig), "--scan-topic", "right_scan")


@pytest.mark.parametrize("form", ["bare", "folder", "file-in-folder"])
def test_a_cut_robot_bag_gives_its_complete_frames(tmp_path: Path, form: str) -> None:
    # colour, depth, CameraInfo and /tf_static, as a robot records them: the rig from the bag
    fmt = "mcap-file" if form == "bare" else "mcap"
    scene = fr.Scene(width=320, height=240, frames=12)  # about 0.4 MB a frame: a few chunks
    bag = fr.write_bag(tmp_path / fr.bag_name(fmt), fr.BagSpec(fmt=fmt, scene=scene))
    given = mcap_file(bag) if form == "file-in-folder" else bag
    check_cut_conversion(bag, given, tmp_path, "--preset", "realsense-hokuyo")
