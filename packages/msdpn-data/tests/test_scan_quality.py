"""Scan quality through the CLI: a frame whose 2D scan has too few valid beams is kept, flagged in
the store, named in the summary and in ``info`` (text and JSON), and left out of training views
unless asked."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_core.projection import project_scan
from msdpn_data.cli import main
from msdpn_data.store import open_store
from msdpn_data.store.schema import FEW_VALID_BEAMS
from msdpn_data.views import DepthView, ViewError
from msdpn_test_helpers import kitti_nclt as fx

BROKEN = ("00/000002", "11/000002")  # the broken frame of each sequence: a 20-point slice ring


def run(*args: str):
    return CliRunner().invoke(main, list(args))


@pytest.fixture(scope="module")
def src(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return fx.write_kitti_odometry(tmp_path_factory.mktemp("src"), {"00": 4, "11": 3},
                                   clouds=fx.broken_slice_clouds({2}))


@pytest.fixture(scope="module")
def converted(src: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("out") / "k.h5"
    result = run("convert", "kitti", str(src), "--out", str(out), "--no-progress")
    assert result.exit_code == 0, result.output
    return out, result.stdout


def valid_beams(path: Path) -> dict[str, int]:
    return {f"{f.sequence}/{f.key}": int(f.scan.valid.sum()) for f in open_store(path)}


def test_the_summary_reports_each_sequence_and_names_the_flagged_frames(converted: tuple[Path, str]) -> None:
    out, summary = converted
    valid = valid_beams(out)
    assert [valid[k] for k in BROKEN] == [20, 20] and min(v for k, v in valid.items() if k not in BROKEN) == 1400
    lines = summary.splitlines()
    assert "sequence 00: 4 written, 0 skipped" in lines and "sequence 11: 3 written, 0 skipped" in lines
    seq00 = lines[lines.index("sequence 00: 4 written, 0 skipped") + 1]
    assert seq00.startswith("  valid beams per scan 20 / 1400 / 1400 (min / median / max), in the image ")
    assert ("flagged: 2 frames with fewer than 100 valid beams (training views leave them out): "
            "00/000002, 11/000002") in lines


def test_the_store_flags_them(converted: tuple[Path, str]) -> None:
    out, _ = converted
    store = open_store(out)
    assert store.attrs["min_valid_beams"] == 100
    flagged = {f"{s}/{k}" for s, k, f in zip(store.table.sequence, store.table.key, store.table.flags, strict=True) if f}
    assert flagged == set(BROKEN) and set(store.table.flags.tolist()) == {0, FEW_VALID_BEAMS}
    with h5py.File(out) as f:
        assert f["sequences/00/flags"].dtype == np.uint8 and f["sequences/00/flags"][()].tolist() == [0, 0, 1, 0]
    assert run("verify", str(out)).exit_code == 0


def test_info_shows_the_same_statistics(converted: tuple[Path, str]) -> None:
    out, summary = converted
    info = json.loads(run("info", "--json", str(out)).stdout)
    assert info["flagged"] == list(BROKEN) and info["min_valid_beams"] == 100
    assert info["sequences"]["00"]["flagged"] == ["000002"] and info["sequences"]["11"]["skipped"] == {}
    q = info["sequences"]["00"]["scan_quality"]
    assert q["valid_beams"] == {"min": 20, "median": 1400.0, "max": 1400}
    # the share in the image: the valid beams landing on the stored image (z-buffered) per valid beam
    store = open_store(out)
    share = [len(project_scan(f.scan, f.camera, f.laser_to_camera)) / f.scan.valid.sum()
             for f in store if f.sequence == "00"]
    assert q["in_image_share"] == pytest.approx({"min": min(share), "median": np.median(share), "max": max(share)})
    assert 0.2 < min(share) < max(share) < 0.5
    assert info["scan_quality"]["valid_beams"]["min"] == 20 and info["frames"] == 7
    text = run("info", str(out)).stdout
    assert ("flagged   2 frames with fewer than 100 valid beams (training views leave them out): "
            "00/000002, 11/000002") in text
    seq00 = summary.splitlines()[summary.splitlines().index("sequence 00: 4 written, 0 skipped") + 1].strip()
    assert f"  scans   {seq00}" in text  # the line convert printed


def test_views_leave_flagged_frames_out_unless_asked(converted: tuple[Path, str]) -> None:
    out, _ = converted
    with pytest.warns(UserWarning, match=r"split 'train': left out 1 flagged frames .*include_flagged=True"):
        train = DepthView(out, split="train", input_method="proj-d", size=(48, 160))
    store = open_store(out)
    assert len(train) == 3 and "000002" not in store.table.key[train.frame_indices].tolist()
    everything = DepthView(out, split="train", input_method="proj-d", size=(48, 160), include_flagged=True)
    assert len(everything) == 4 and everything[2]["meta"]["key"] == "000002"


def test_the_threshold_is_an_option(src: Path, tmp_path: Path) -> None:
    none = tmp_path / "none.h5"
    assert run("convert", "kitti", str(src), "--out", str(none), "--min-valid-beams", "0", "--no-progress").exit_code == 0
    assert not open_store(none).table.flags.any()
    assert "flagged   off" in run("info", str(none)).stdout
    every = tmp_path / "every.h5"
    result = run("convert", "kitti", str(src), "--out", str(every), "--min-valid-beams", "1401", "--no-progress")
    assert "flagged: 7 frames with fewer than 1401 valid beams" in result.stdout
    with pytest.raises(ViewError, match="every frame of split 'train' is flagged"), pytest.warns(UserWarning):
        DepthView(every, split="train", input_method="proj-d", size=(48, 160))
    # a resume must repeat the threshold: the flags depend on it
    again = run("convert", "kitti", str(src), "--out", str(every), "--min-valid-beams", "100", "--no-progress")
    assert again.exit_code == 1 and "min_valid_beams: 1401 there, 100 now" in again.stderr
    for sub in ("kitti", "nclt", "rosbag", "kaist"):
        text = run("convert", sub, "--help").stdout
        assert "--workers" in text and "--min-valid-beams" in text and "[default: 100;" in text


def test_verify_recomputes_the_flags(converted: tuple[Path, str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.h5"
    shutil.copy(converted[0], bad)
    with h5py.File(bad, "r+") as f:
        f["sequences/11/flags"][0] = FEW_VALID_BEAMS
    result = run("verify", str(bad))
    assert result.exit_code == 1
    assert "frame 4 (11/000000): flags 1, but its scan has 1400 valid beams (flagged below 100)" in result.stderr
