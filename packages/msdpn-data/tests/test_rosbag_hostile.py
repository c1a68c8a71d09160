"""A recording whose compressed images declare 15000x15000 pixels in 200 KB (a PNG and a JPEG
among the real Hokuyo scans' frames): ``convert rosbag`` skips each such frame, counted, from its
header, before it is decoded; the crafted bytes reach no output and nothing appears outside
``--out``. The same bomb as the first frame, which sets the recording's size, is one line: no
camera has that many pixels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.store import open_store
from msdpn_data.testing import bags as fr
from msdpn_data.testing.image_bombs import BOMBED, bombed_bag, bombs
from msdpn_test_helpers.compare import files_holding
from msdpn_test_helpers.real import real_hokuyo_bags

REAL_EXCERPT = Path(__file__).parent / "data" / fr.HOKUYO_EXCERPT
REAL_BAGS = real_hokuyo_bags()


@pytest.mark.parametrize("real", REAL_BAGS)
def test_images_that_declare_another_size_are_skipped_undecoded(tmp_path: Path, real: Path) -> None:
    bag = tmp_path / "real.bag"
    scans, rig = bombed_bag(bag, real, fr.Scene())
    out = tmp_path / "out"
    out.mkdir()
    before = set(tmp_path.rglob("*"))
    result = CliRunner().invoke(main, ["convert", "rosbag", str(bag), "--out", str(out / "real.h5"), "--rig",
                                       str(rig), "--scan-topic", "right_scan", "--no-progress"])
    assert result.exit_code == 0, result.output
    assert f"frames written: {len(scans) - 2}" in result.output and "frames skipped: 2" in result.output
    assert "2 skipped (image size: 2)" in result.output
    with open_store(out / "real.h5") as store:
        stamps = [s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 + 0.003 for s in scans]
        kept = [t for k, t in enumerate(stamps) if k not in BOMBED]
        np.testing.assert_allclose([f.timestamp for f in store], kept, atol=1e-6)
    assert all(out in p.parents for p in set(tmp_path.rglob("*")) - before)
    for data in bombs().values():  # the header and first bytes of each bomb: in the bag alone
        assert files_holding(tmp_path, data[:100]) == [bag]


def test_a_first_image_of_too_many_pixels_is_one_line(tmp_path: Path, one_line_error) -> None:
    bag = tmp_path / "real.bag"
    _, rig = bombed_bag(bag, REAL_EXCERPT, fr.Scene(), {0: "jpeg"})
    out = tmp_path / "out"
    out.mkdir()
    before = sorted(tmp_path.rglob("*"))
    result = CliRunner().invoke(main, ["convert", "rosbag", str(bag), "--out", str(out / "real.h5"), "--rig",
                                       str(rig), "--scan-topic", "right_scan", "--no-progress"])
    one_line_error(result, f"{bag} [{fr.COLOR_TOPIC}]: image is 15000x15000 (HxW), more than 67108864 pixels")
    assert sorted(tmp_path.rglob("*")) == before
