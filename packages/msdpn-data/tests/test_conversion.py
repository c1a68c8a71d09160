"""What every converter shares: time matching, split specs, skips, the summary, resuming."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_core.camera import PinholeCamera
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform
from msdpn_data.cli import main
from msdpn_data.cli.options import expand_items, parse_groups
from msdpn_data.converters.executor import run_conversion
from msdpn_data.converters.jobs import FrameJob, SequenceJob, SkipFrame, SourceFrame
from msdpn_data.converters.matching import match_nearest
from msdpn_data.converters.summary import ConversionSummary
from msdpn_data.store import StoreWriter, open_store
from msdpn_test_helpers import kitti_nclt as fx
from msdpn_test_helpers import resume as rc


def test_match_nearest_within_tolerance() -> None:
    ref = np.array([0.30, 0.10, 0.20, 0.50])  # unsorted on purpose
    query = np.array([0.0949, 0.1500, 0.26, 0.40, 0.5125, 0.5126, -1.0])
    got = match_nearest(query, ref, tolerance=0.0125)
    # 0.0949 -> 0.10 (5.1 ms); 0.15 is 50 ms from both; 0.26 is 40 ms from 0.30; 0.5125 is on the edge
    np.testing.assert_array_equal(got, [1, -1, -1, -1, 3, -1, -1])
    np.testing.assert_array_equal(match_nearest(query, ref, tolerance=0.06), [1, 1, 0, -1, 3, 3, -1])
    assert match_nearest(query, np.array([]), 1.0).tolist() == [-1] * len(query)


def test_split_specs() -> None:
    assert expand_items("00-02,05", "--x") == ["00", "01", "02", "05"]
    assert expand_items("2012-01-08,2012-01-15", "--x") == ["2012-01-08", "2012-01-15"]
    assert parse_groups(["train=00-01", "test=2011_09_26_*"], "--split") == {
        "00": "train", "01": "train", "2011_09_26_*": "test",
    }
    with pytest.raises(click.BadParameter, match="expected NAME=ITEMS"):
        parse_groups(["train"], "--split")
    with pytest.raises(click.BadParameter, match="empty range"):
        expand_items("05-02", "--split")


def _job(name: str, n: int) -> SequenceJob:
    cam = PinholeCamera(fx=10.0, fy=10.0, cx=3.5, cy=2.5, width=8, height=6)
    scan = LaserScan(np.array([1.0, 2.0], np.float32), -0.1, 0.1)

    def loader(i: int):  # noqa: ANN202
        def load() -> SourceFrame:
            if i == 2:
                raise SkipFrame("image unreadable")
            return SourceFrame(np.full((6, 8, 3), i, np.uint8), np.full((6, 8), 1.5, np.float32), scan)
        return load

    frames = [FrameJob(f"{i:03d}", float(i), loader(i)) for i in range(n)]
    frames.append(FrameJob("late", 99.0, skip_reason="no scan within 12.5 ms"))
    return SequenceJob(name, "train", cam, RigidTransform.identity(), frames)


def test_run_conversion_counts_skips_and_resumes(tmp_path: Path) -> None:
    path = tmp_path / "s.h5"
    common = dict(dataset="t", depth_units="m", depth_range=(0.1, 10.0), command="msdpn-data t", options={})
    with pytest.raises(RuntimeError):
        with StoreWriter.open(path, batch_frames=1, **common) as w:
            run_conversion(w, [_job("a", 2)], progress=False)
            raise RuntimeError("interrupted")  # leaves an incomplete store behind
    with StoreWriter.open(path, batch_frames=1, **common) as w:
        summary = run_conversion(w, [_job("a", 4)], progress=False)
    assert (summary.written, summary.already_present) == (1, 2)
    assert summary.skipped == {"image unreadable": 1, "no scan within 12.5 ms": 1}
    text = summary.format()
    assert "frames written: 1" in text and "(resumed): 2" in text and "1  image unreadable" in text
    store = open_store(path)
    assert [f.key for f in store] == ["000", "001", "003"]
    assert store.attrs_all["summary"]["skipped"] == {"image unreadable": 1, "no scan within 12.5 ms": 1}


def test_summary_format_lists_reasons() -> None:
    s = ConversionSummary(written=3)
    s.skipped["b"] += 2
    s.skipped["a"] += 1
    s.notes.append("note")
    assert s.format().splitlines() == ["frames written: 3", "frames skipped: 3", "         1  a",
                                       "         2  b", "note"]


def test_sigkill_mid_conversion_then_rerun_equals_clean_run(tmp_path: Path) -> None:
    src = fx.write_kitti_odometry(tmp_path / "src", {"00": 12, "11": 4})
    out = tmp_path / "killed.h5"
    # the incomplete store is refused, naming the command that resumes it: the check runs that
    rc.sigkill_then_resume(["convert", "kitti", str(src), "--out", str(out)], out, total=16)
    clean = tmp_path / "clean.h5"
    result = CliRunner().invoke(main, ["convert", "kitti", str(src), "--out", str(clean), "--no-progress"])
    assert result.exit_code == 0, result.output
    a, b = rc.frames_of(out), rc.frames_of(clean)
    assert sorted(a) == sorted(b) and len(a) == 16
    for key in a:
        for x, y in zip(a[key], b[key], strict=True):
            np.testing.assert_array_equal(x, y)
