"""``predict --bag`` on a recording whose compressed images declare 15000x15000 pixels in 200 KB
(a PNG and a JPEG among the real Hokuyo scans' frames): each such frame is skipped from its
header, before it is decoded, and counted in the summary; the crafted bytes reach no output
(the stream copies the input images of the frames it predicts) and nothing appears outside the
folder of ``--out``. The same bomb as the first frame, which sets the recording's size, is
one line: no camera has that many pixels."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.testing import untrained_checkpoint
from msdpn_data.testing import bags as fr
from msdpn_data.testing.image_bombs import BOMBED, bombed_bag, bombs
from msdpn_test_helpers.compare import files_holding
from msdpn_test_helpers.real import real_hokuyo_bags
from rosbags.highlevel import AnyReader

pytestmark = pytest.mark.usefixtures("one_thread")

REAL_EXCERPT = Path(__file__).resolve().parents[2] / "msdpn-data" / "tests" / "data" / fr.HOKUYO_EXCERPT
REAL_BAGS = real_hokuyo_bags()


@pytest.mark.parametrize("real", REAL_BAGS)
def test_images_that_declare_another_size_are_skipped_undecoded(tmp_path: Path, real: Path) -> None:
    checkpoint = untrained_checkpoint(tmp_path / "ckpt" / "msdpn.safetensors", input_method="ref-d",
                                      model_args={"stages": 1})
    bag = tmp_path / "real.bag"
    scans, rig = bombed_bag(bag, real, fr.Scene())
    out = tmp_path / "out"
    out.mkdir()
    before = set(tmp_path.rglob("*"))
    res = CliRunner().invoke(main, ["predict", "--checkpoint", str(checkpoint), "--bag", str(bag), "--rig", str(rig),
                                    "--scan-topic", "right_scan", "--out", str(out / "depth.mcap"), "--no-progress"])
    assert res.exit_code == 0, res.output
    n = len(scans)
    assert f"wrote {n - 2} frames" in res.stdout and "skipped 2 (2 image size)" in res.stdout
    summary = json.loads((out / "depth.summary.json").read_text())
    assert summary["skip_reasons"] == {"image size": 2} and summary["frames_not_reached"] == 0
    assert [s["frame"] for s in summary["skipped"]] == sorted(BOMBED)
    with AnyReader([out / "depth.mcap"]) as reader:
        depth = [c for c in reader.connections if c.topic == "/msdpn/depth"]
        stamps = [reader.deserialize(raw, c.msgtype).header.stamp for c, _, raw in reader.messages(depth)]
    want = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec + 3_000_000 for k, s in enumerate(scans) if k not in BOMBED]
    assert [s.sec * 10**9 + s.nanosec for s in stamps] == want
    assert all(out in p.parents for p in set(tmp_path.rglob("*")) - before)
    for data in bombs().values():  # the header and first bytes of each bomb: in the bag alone
        assert files_holding(tmp_path, data[:100]) == [bag]


def test_a_first_image_of_too_many_pixels_is_one_line(tmp_path: Path, one_line_error) -> None:
    bag = tmp_path / "real.bag"
    _, rig = bombed_bag(bag, REAL_EXCERPT, fr.Scene(), {0: "png"})
    checkpoint = untrained_checkpoint(tmp_path / "msdpn.safetensors", input_method="ref-d", model_args={"stages": 1})
    before = sorted(tmp_path.rglob("*"))
    res = CliRunner().invoke(main, ["predict", "--checkpoint", str(checkpoint), "--bag", str(bag),
                                    "--rig", str(rig), "--scan-topic", "right_scan", "--out",
                                    str(tmp_path / "out" / "depth.mcap"), "--no-progress"])
    one_line_error(res, f"{bag} [{fr.COLOR_TOPIC}]: image is 15000x15000 (HxW), more than 67108864 pixels")
    assert sorted(tmp_path.rglob("*")) == before and files_holding(tmp_path, bombs()["png"][:100]) == [bag]
