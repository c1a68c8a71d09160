"""A full disk in ``msdpn-bench``: a checkpoint whose write finds no room leaves the previous
``last.safetensors`` intact and no temporary file, the log is never cut mid-record, the line
names the file, what it keeps and the command that resumes (``train ... --resume``), and that
command finishes the run once there is room. Kept evaluations and exports are replaced in one
step the same way (``msdpn_core.atomic``).

The disk is a small tmpfs (``small_disk``, root) or, where none can be mounted, a file-size limit.
"""

from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path

import pytest
from msdpn_bench.checkpoint import checkpoint_meta, load_checkpoint
from msdpn_bench.cli import options as opt
from msdpn_bench.train import LAST, train
from msdpn_core.atomic import atomic_write
from msdpn_core.errors import DiskFullError
from msdpn_test_helpers.disk import SmallDisk

CLI = [sys.executable, "-m", "msdpn_bench.cli"]


def test_a_checkpoint_that_does_not_fit_keeps_the_last_one(small_disk: SmallDisk, tiny: list[str],
                                                           tiny_store: Path, one_thread: None) -> None:
    sets = [*tiny, "optim.epochs=2"]
    out = small_disk.path / "run"
    handle = opt.dataset(str(tiny_store), None)
    cfg = opt.run_config("quick", None, tuple(sets), handle, input_method="proj-d")
    train(cfg, handle, out, progress=False, stop_after=1)  # epoch 1, with room
    before = (out / LAST).read_bytes()
    assert checkpoint_meta(out / LAST)["epoch"] == 1

    small_disk.fill(len(before) // 2)  # room for the logs, not for another checkpoint
    args = ["train", "--dataset", str(tiny_store), "--preset", "quick", "--input-method", "proj-d",
            "--out", str(out), "--resume", "--no-progress", *[x for s in sets for x in ("--set", s)]]
    failed = small_disk.run([*CLI, *args])
    assert failed.returncode == 1, failed.stdout + failed.stderr
    lines = failed.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ") and "Traceback" not in failed.stderr, failed.stderr
    line = lines[-1]
    for needle in (f"{out / LAST}: ", "last.safetensors still holds the checkpoint of epoch 1, intact",
                   "resume with: msdpn-bench train", "--resume"):
        assert needle in line, line
    assert (out / LAST).read_bytes() == before  # the previous checkpoint, byte for byte
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]
    records = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in records] == [1, 2]  # whole records, the second epoch's logged

    small_disk.free()
    resume = shlex.split(line.split("resume with: ", 1)[1])
    done = small_disk.run([*CLI, *resume[1:]])
    assert done.returncode == 0, done.stderr
    assert load_checkpoint(out / LAST).meta["epoch"] == 2 and checkpoint_meta(out / LAST)["complete"]
    assert [json.loads(x)["epoch"] for x in (out / "metrics.jsonl").read_text().splitlines()] == [1, 2]


def test_a_file_replaced_in_one_step_keeps_its_content_on_a_full_disk(small_disk: SmallDisk) -> None:
    """What Runner.evaluate's kept evaluations, export's files and train's config are written
    with: a full disk leaves the file as it was, and no temporary file."""
    target = small_disk.path / "evaluations" / "kept.json"
    target.parent.mkdir()
    with atomic_write(target) as tmp:
        tmp.write_text('{"rmse": 1.0}')
    small_disk.fill(4096)
    script = ("import sys; from msdpn_core.atomic import atomic_write\n"
              "with atomic_write(sys.argv[1]) as tmp:\n    tmp.write_bytes(bytes(1 << 20))\n")
    failed = small_disk.run([sys.executable, "-c", script, str(target)])
    assert failed.returncode == 1 and "DiskFullError" in failed.stderr, failed.stderr
    assert f"{target}: " in failed.stderr.strip().splitlines()[-1]
    assert target.read_text() == '{"rmse": 1.0}' and sorted(p.name for p in target.parent.iterdir()) == ["kept.json"]


@pytest.mark.parametrize("message", [
    "Error while serializing: I/O error: No space left on device (os error 28)",  # safetensors
    "Can't write unprocessed chunk data (file write failed: errno = 28, error message = 'x')",  # HDF5
    "[Errno 122] Disk quota exceeded",
])
def test_what_libraries_raise_for_a_full_disk_is_recognised(message: str) -> None:
    from msdpn_core.errors import disk_full_error

    full = disk_full_error(RuntimeError(message))
    assert isinstance(full, DiskFullError) and "free space, then run the same command again" in str(full)
    assert disk_full_error(RuntimeError("an unrelated failure")) is None
