"""``convert --workers N``: sequences converted in parallel processes give the store ``--workers 1``
gives, byte for byte, also after a SIGKILL and a resume; a worker's error is one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from msdpn_data.store import open_store
from msdpn_test_helpers import kitti_nclt as fx
from msdpn_test_helpers import resume as rc
from msdpn_test_helpers import sweeps
from msdpn_test_helpers.compare import moved_aside, tree_bytes
from msdpn_test_helpers.real import shared_data_dir

SEQUENCES = {"00": 5, "01": 3, "02": 6, "11": 4}  # unequal: the workers end in another order
_SHARED = shared_data_dir(Path(__file__))


def convert(src: Path, out: Path, *args: str) -> subprocess.CompletedProcess:
    """``msdpn-data convert kitti SRC --out OUT ARGS`` in a subprocess (workers are spawned)."""
    return subprocess.run([sys.executable, "-m", "msdpn_data.cli", "convert", "kitti", str(src),
                           "--out", str(out), "--no-progress", *args],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def src(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return fx.write_kitti_odometry(tmp_path_factory.mktemp("src"), SEQUENCES, missing_scan=("01", 1),
                                   clouds=fx.broken_slice_clouds({2}))


@pytest.mark.parametrize("suffix", ["h5", "zarr"])
def test_workers_write_the_same_store(src: Path, tmp_path: Path, suffix: str) -> None:
    runs, out = {}, tmp_path / f"k.{suffix}"
    for workers in ("1", "2", "3"):
        done = convert(src, out, "--workers", workers)
        assert done.returncode == 0, done.stderr
        runs[workers] = (tree_bytes(moved_aside(out)), done.stdout)
    assert runs["2"] == runs["1"] and runs["3"] == runs["1"]  # the summary too
    summary = runs["1"][1]
    assert "sequence 01: 2 written, 1 skipped (no Velodyne scan for the image: 1)" in summary
    assert "flagged: 4 frames with fewer than 100 valid beams" in summary
    assert "--workers" not in open_store(tmp_path / f"2-k.{suffix}").attrs_all["command"]


def test_sigkill_with_workers_then_resume_equals_clean_run(src: Path, tmp_path: Path) -> None:
    out = tmp_path / "k.h5"
    rc.sigkill_then_resume(["convert", "kitti", str(src), "--out", str(out), "--workers", "2"], out,
                           total=sum(SEQUENCES.values()) - 1, resume_args=["--workers", "2"])
    resumed = moved_aside(out)
    # the store records the killed run's command, without --workers
    assert convert(src, out, "--batch-frames", "1").returncode == 0
    assert tree_bytes(resumed) == tree_bytes(out)


@pytest.mark.parametrize("broken", ["02/000003", "00/000000"])  # late; at once, before others begin
def test_an_error_in_a_worker_is_one_line_and_leaves_no_store(src: Path, tmp_path: Path, broken: str) -> None:
    bad = tmp_path / "src"
    subprocess.run(["cp", "-r", str(src), str(bad)], check=True)
    sequence, frame = broken.split("/")
    cloud = bad / "sequences" / sequence / "velodyne" / f"{frame}.bin"
    cloud.write_bytes(b"\0" * 10)  # not 16-byte points
    out = tmp_path / "k.h5"
    failed = convert(bad, out, "--workers", "2")
    assert failed.returncode == 1
    lines = failed.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and cloud.name in lines[0], failed.stderr
    assert not out.exists()  # the work done is kept in k.h5.partial, for a resume
    cloud.unlink()
    resumed = convert(bad, out, "--workers", "2")
    assert resumed.returncode == 0, resumed.stderr
    assert len(open_store(out)) == sum(SEQUENCES.values()) - 2
    if sequence == "02":  # 00 and 01 (7 frames) were converted before the error, and kept
        assert int(resumed.stdout.split("(resumed): ")[1].split()[0]) >= 7, resumed.stdout


@pytest.mark.skipif(_SHARED is None, reason="no shared real data folder (../shared/data)")
def test_workers_write_the_same_store_from_real_kitti_frames(tmp_path: Path) -> None:
    # a worker rebuilds its drive's job with the slice height the main process estimated from
    # the real Velodyne sweep and the image size from the PNG header: the same bytes
    src = sweeps.real_kitti_drives(tmp_path / "src", _SHARED / sweeps.KITTI_SAMPLE, drives=2, frames=3)
    runs, out = {}, tmp_path / "r.h5"
    for workers in ("1", "2"):
        done = convert(src.parent, out, "--workers", workers)
        assert done.returncode == 0, done.stderr
        runs[workers] = (tree_bytes(moved_aside(out)), done.stdout)
    assert runs["2"] == runs["1"]
