"""The check every converter's resume test shares: SIGKILL a conversion, resume it, compare."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def frames_of(path: Path) -> dict[tuple[str, str], tuple]:
    """Every frame's arrays and metadata, keyed by (sequence, key), for comparing stores."""
    from msdpn_data.store import open_store

    return {(f.sequence, f.key): (f.rgb, f.depth, f.scan.ranges, f.timestamp, f.split,
                                  f.laser_to_camera.matrix, f.camera.K) for f in open_store(path)}


def children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (read from ``/proc``; empty elsewhere)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:  # gone meanwhile
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def running(pid: int) -> bool:
    """Whether ``pid`` is a live process (not gone, not a zombie)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def sigkill_then_resume(args: list[str], out: Path, total: int, resume_args: Sequence[str] = ()) -> str:
    """Run ``msdpn-data ARGS`` (with ``--batch-frames 1``) in a subprocess, SIGKILL it once three
    batches are committed, check that none of its child processes (workers) outlives it by
    more than a few seconds, then run the command the incomplete store names, plus
    ``resume_args``; returns its stdout."""
    import os
    import shlex
    import signal
    import subprocess
    import sys
    import time

    import pytest
    from msdpn_data.store import open_store

    cmd = [sys.executable, "-m", "msdpn_data.cli", *args, "--batch-frames", "1", "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    partial = out.with_name(out.name + ".partial")
    deadline = time.monotonic() + 120
    while len(list(partial.glob("batch-*.h5"))) < 3 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.002)
    workers = children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL, "the conversion finished before it could be killed"
    deadline = time.monotonic() + 10
    while any(running(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(running(w) for w in workers), "a worker outlived the killed conversion"
    assert not out.exists() and partial.is_dir()
    with pytest.raises(Exception, match="resume it with: msdpn-data convert") as refused:
        open_store(out)
    resume = shlex.split(str(refused.value).split("resume it with: ")[1])
    rerun = subprocess.run([sys.executable, "-m", "msdpn_data.cli", *resume[1:], *resume_args], capture_output=True,
                           text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    resumed = int(rerun.stdout.split("(resumed): ")[1].split()[0])
    assert 3 <= resumed < total and f"frames written: {total - resumed}\n" in rerun.stdout, rerun.stdout
    return rerun.stdout
