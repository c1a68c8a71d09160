"""A full disk: every ``msdpn-data`` command that writes turns it into one line naming the file,
what the store holds so far and the command that resumes; nothing written before is damaged,
and once there is room the same command resumes to the store a clean run writes.

The disk is a small tmpfs (``small_disk``, root) or, where none can be mounted, a file-size limit
(``RLIMIT_FSIZE``: ``EFBIG``); the commands run in subprocesses, as a user runs them.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import h5py
import pytest
from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.store import open_store
from msdpn_data.store.hdf5 import read_attrs
from msdpn_data.store.info import disk_size
from msdpn_data.store.sidecar import BATCH_GLOB, partial_dir
from msdpn_test_helpers import kitti_nclt as fx
from msdpn_test_helpers import sweeps
from msdpn_test_helpers.compare import assert_same, content, moved_aside, tree_bytes
from msdpn_test_helpers.disk import SmallDisk
from msdpn_test_helpers.real import shared_data_dir

CLI = [sys.executable, "-m", "msdpn_data.cli"]
_SHARED = shared_data_dir(Path(__file__))


def one_line(done: object, *needles: str) -> str:
    """The command failed with exit 1 and one ``error:`` line holding every needle."""
    assert done.returncode == 1, done.stdout + done.stderr  # type: ignore[attr-defined]
    lines = done.stderr.strip().splitlines()  # type: ignore[attr-defined]
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr  # type: ignore[attr-defined]
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def kitti_source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two KITTI odometry sequences of three full-size frames (about 8.5 MB as a store)."""
    return fx.write_kitti_odometry(tmp_path_factory.mktemp("src"), {"00": 3, "01": 3})


def writing_commands(kitti_source: Path) -> dict[str, list[str]]:
    return {
        "convert": ["convert", "kitti", str(kitti_source), "--no-progress", "--batch-frames", "2"],
        "synth": ["synth", "--frames", "10", "--test-frames", "4", "--min-length", "4", "--max-length", "6",
                  "--no-progress"],
    }


@pytest.mark.parametrize(("command", "workers", "room"), [
    ("convert", "1", 0.6),    # the batches fit, the store being assembled does not
    ("convert", "2", 0.1),    # a worker's batch does not fit
    ("synth", "1", 0.5),
])
def test_a_full_disk_is_one_line_and_the_same_command_resumes(
        small_disk: SmallDisk, kitti_source: Path, tmp_path: Path, command: str, workers: str, room: float) -> None:
    args = writing_commands(kitti_source)[command] + ["--workers", workers]
    clean = tmp_path / "clean.h5"
    done = small_disk.run([*CLI, *args, "--out", str(clean)])
    assert done.returncode == 0, done.stderr
    size = disk_size(clean)

    out = small_disk.path / "store.h5"
    small_disk.fill(int(room * size))
    failed = small_disk.run([*CLI, *args, "--out", str(out)])
    line = one_line(failed, f"{partial_dir(out)}/", "so far", f"resume with: msdpn-data {args[0]}",
                    f"--out {out}")
    assert any(reason in line for reason in ("no space left on the device", "largest size allowed")), line
    assert not out.exists()
    left = sorted(p.name for p in partial_dir(out).iterdir())
    assert not [n for n in left if n.endswith(".tmp") or n.startswith("assembling")], left  # nothing half-written
    committed = sorted(partial_dir(out).glob(BATCH_GLOB))
    frames = sum(len(read_attrs_of(b)["key"]) for b in committed)  # each committed batch reads whole
    assert f"the store holds {frames} frame" in line

    small_disk.free()
    resume = shlex.split(line.split("resume with: ", 1)[1])
    assert resume[0] == "msdpn-data"
    resumed = small_disk.run([*CLI, *resume[1:]])
    assert resumed.returncode == 0, resumed.stderr
    if committed:
        assert "already" in resumed.stdout  # the frames committed before the disk filled were kept
    resumed_store = moved_aside(out)
    again = small_disk.run([*CLI, *args, "--out", str(out)])  # a clean run at the same path
    assert again.returncode == 0, again.stderr
    assert tree_bytes(resumed_store) == tree_bytes(out)


def read_attrs_of(batch: Path) -> dict[str, object]:
    with h5py.File(batch, "r") as f:
        return read_attrs(f)


@pytest.fixture(scope="module")
def kitti_parts(kitti_source: Path, tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Each sequence of :func:`kitti_source` converted into a store of its own."""
    folder = tmp_path_factory.mktemp("parts")
    parts = []
    for seq in ("00", "01"):
        parts.append(folder / f"part-{seq}.h5")
        result = CliRunner().invoke(main, ["convert", "kitti", str(kitti_source), "--sequences", seq,
                                           "--out", str(parts[-1]), "--no-progress"])
        assert result.exit_code == 0, result.output
    return parts


@pytest.mark.parametrize("command", ["copy", "merge"])
def test_copy_and_merge_leave_nothing_on_a_full_disk(small_disk: SmallDisk, kitti_parts: list[Path],
                                                     command: str) -> None:
    out = small_disk.path / "out.h5"
    args = (["copy", str(kitti_parts[0]), str(out), "--codec", "gzip"] if command == "copy"
            else ["merge", *map(str, kitti_parts), "--out", str(out)])
    small_disk.fill(disk_size(kitti_parts[0]) // 3)
    failed = small_disk.run([*CLI, *args])
    one_line(failed, f"{partial_dir(out)}/", f"nothing of {out} is left", f"resume with: msdpn-data {command}")
    assert not out.exists() and not partial_dir(out).exists()
    small_disk.free()
    done = small_disk.run([*CLI, *args])
    assert done.returncode == 0, done.stderr
    if command == "copy":
        assert_same(content(out), content(kitti_parts[0]))
    else:
        assert len(open_store(out)) == sum(len(open_store(p)) for p in kitti_parts)


@pytest.mark.skipif(_SHARED is None, reason="no shared real data folder (../shared/data)")
@pytest.mark.parametrize("room", [
    0.5,  # the first batch's frames fit, its last HDF5 metadata does not (was h5py tracebacks, then SIGSEGV)
    0.8,  # the batches fit, the store being assembled does not
])
def test_a_full_disk_during_a_real_kitti_conversion_exits_with_one_line(
        small_disk: SmallDisk, tmp_path: Path, room: float) -> None:
    if not small_disk.tmpfs:
        pytest.skip("needs a tmpfs (root): a file-size limit fails writes before HDF5 buffers them")
    src = sweeps.real_kitti_drives(tmp_path / "src", _SHARED / sweeps.KITTI_SAMPLE, drives=2, frames=3)
    args = ["convert", "kitti", str(src.parent), "--no-progress", "--layout", "raw"]
    clean = tmp_path / "clean.h5"
    done = small_disk.run([*CLI, *args, "--out", str(clean)])
    assert done.returncode == 0, done.stderr

    out = small_disk.path / "store.h5"
    small_disk.fill(int(room * disk_size(clean)))
    failed = small_disk.run([*CLI, *args, "--out", str(out)])
    assert failed.returncode == 1, f"exit {failed.returncode}: {failed.stderr}"  # a status, not a signal
    (line,) = failed.stderr.splitlines()  # that one line and nothing else: no h5py traceback
    assert line.startswith("error: ") and "no space left on the device" in line, line
    # the resume names the options given, not every default
    resume = shlex.split(line.split("resume with: ", 1)[1])
    assert resume == ["msdpn-data", *args[:3], "--out", str(out), "--no-progress", "--layout", "raw"], line

    small_disk.free()
    resumed = small_disk.run([*CLI, *resume[1:]])
    assert resumed.returncode == 0, resumed.stderr
    resumed_store = moved_aside(out)
    again = small_disk.run([*CLI, *args, "--out", str(out)])  # a clean conversion at the same path
    assert again.returncode == 0, again.stderr
    assert tree_bytes(resumed_store) == tree_bytes(out)
