"""Crash safety for real: a writer subprocess is SIGKILLed at chosen points, then resumed, and
the result must equal a clean run's store byte for byte."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from msdpn_data.store import StoreError, StoreIncompleteError, open_store
from msdpn_test_helpers.compare import tree_bytes

# The test's own converter: two sequences, 14 frames each, every 5th frame skipped, batches of 4.
# MSDPN_TEST_KILL="<point>:<n>" makes it SIGKILL itself at the n-th occurrence of <point>.
WRITER = r'''
import json, os, shutil, signal, sys, time
from msdpn_data.store import StoreWriter, assemble, sidecar, writer as writer_mod
from msdpn_data.testing.stores import frame_content, rig

point, _, n = os.environ.get("MSDPN_TEST_KILL", "").partition(":")
n = int(n or 0)
counts = {}

def hit(name):
    counts[name] = counts.get(name, 0) + 1
    if name == point and counts[name] == n:
        os.kill(os.getpid(), signal.SIGKILL)

def hooked_rename(tmp, final):  # sidecar._rename, killable on either side of the rename
    hit("commit-before")
    os.replace(tmp, final)
    hit("commit-after")
    sidecar.fsync_dir(final.parent)
sidecar._rename = hooked_rename

write_sequence = assemble._write_sequence
def hooked_write_sequence(*args, **kwargs):
    hit("assemble")
    write_sequence(*args, **kwargs)
assemble._write_sequence = hooked_write_sequence

rmtree = shutil.rmtree
def hooked_rmtree(path, *args, **kwargs):
    if str(path).endswith(".partial"):
        hit("cleanup")
    rmtree(path, *args, **kwargs)
writer_mod.shutil.rmtree = hooked_rmtree

out, options = sys.argv[1], json.loads(sys.argv[2])
delay = float(os.environ.get("MSDPN_TEST_DELAY", "0"))
camera, laser_to_camera = rig((24, 32))
with StoreWriter.open(out, dataset="crash-test", depth_units="m", depth_range=(0.1, 20.0),
                      command="python writer.py OUT", options=options, batch_frames=4) as w:
    for s in range(2):
        name = f"seq-{s}"
        w.add_sequence(name, camera=camera, laser_to_camera=laser_to_camera,
                       provenance={"sources": [f"scene-{s}"], "tool": "test"})
        for k in range(14):
            if k % 5 == 3:
                w.skip("odd frame out")
                continue
            key = f"{s}-{k:03d}"
            if w.has_frame(name, key):
                continue
            rgb, depth, scan = frame_content(k + 20 * s, (24, 32), 2.0, 91)
            w.add_frame(name, key=key, rgb=rgb, depth=depth, scan=scan, timestamp=k * 0.1,
                        split="train" if k < 10 else "test")
            hit("frame")
            time.sleep(delay)
print(json.dumps(w.summary()))
'''

OPTIONS = json.dumps({"wall": 2.0})


def run_writer(script: Path, out: Path, kill: str = "", options: str = OPTIONS,
               delay: float = 0.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, MSDPN_TEST_KILL=kill, MSDPN_TEST_DELAY=str(delay))
    return subprocess.run([sys.executable, str(script), str(out), options], env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def script(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("script") / "writer.py"
    path.write_text(WRITER)
    return path


@pytest.fixture(scope="module")
def clean_runs(script: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A clean run's store per backend, written by the same script without a kill."""
    out = {}
    for suffix in ("h5", "zarr"):
        path = tmp_path_factory.mktemp("clean") / f"out.{suffix}"
        done = run_writer(script, path)
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout) == {"written": 22, "frames": 22, "skipped": {"odd frame out": 6}}
        out[suffix] = path
    return out


@pytest.fixture
def clean(clean_runs: dict[str, Path]) -> Path:
    return clean_runs["h5"]


KILLS = [
    ("h5", ["frame:5"]),                     # mid-batch, uncommitted frames lost
    ("h5", ["commit-before:2"]),             # a whole .tmp batch left behind, never renamed
    ("h5", ["commit-after:3"]),              # renamed, directory not yet fsynced
    ("h5", ["commit-before:1", "frame:9"]),  # killed twice (first in the manifest), resumed
    ("h5", ["assemble:2"]),                  # during assembly, first sequence written
    ("h5", ["cleanup:1"]),                   # after the final rename, before the clean-up
    ("zarr", ["commit-before:3", "frame:14"]),
    ("zarr", ["assemble:2"]),
    ("zarr", ["cleanup:1"]),
]


@pytest.mark.parametrize(("suffix", "kills"), KILLS, ids=[f"{b}-{'+'.join(k)}" for b, k in KILLS])
def test_killed_and_resumed_equals_clean_run(suffix: str, kills: list[str], clean_runs: dict[str, Path],
                                             script: Path, tmp_path: Path) -> None:
    clean = clean_runs[suffix]
    out = tmp_path / clean.name
    for kill in kills:
        died = run_writer(script, out, kill)
        assert died.returncode == -signal.SIGKILL, died.stderr
        if kill.startswith("cleanup"):
            assert len(open_store(out)) == 22  # complete: renamed before the kill
        else:
            # the first commit is the manifest: before it, the command is not yet known
            message = "re-run the conversion" if kill == "commit-before:1" else "resume it with: python writer.py OUT"
            with pytest.raises(StoreIncompleteError, match=f"incomplete store: .*{message}"):
                open_store(out)
    resumed = run_writer(script, out)
    assert resumed.returncode == 0, resumed.stderr
    summary = json.loads(resumed.stdout)
    assert summary["frames"] == 22 and summary["skipped"] == {"odd frame out": 6}
    assert not (tmp_path / (clean.name + ".partial")).exists()
    assert tree_bytes(out) == tree_bytes(clean)


def test_killed_from_outside_at_random_times(clean: Path, script: Path, tmp_path: Path) -> None:
    """Real external SIGKILLs while frames stream (50 ms each), three times, then a resume."""
    out = tmp_path / clean.name
    env = dict(os.environ, MSDPN_TEST_KILL="", MSDPN_TEST_DELAY="0.05")
    for wait in (0.9, 1.2, 1.0):
        proc = subprocess.Popen([sys.executable, str(script), str(out), OPTIONS], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(wait)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    resumed = run_writer(script, out)
    assert resumed.returncode == 0, resumed.stderr
    assert tree_bytes(out) == tree_bytes(clean)


def test_resume_with_other_options_is_refused(script: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.h5"
    assert run_writer(script, out, "frame:6").returncode == -signal.SIGKILL
    refused = run_writer(script, out, options=json.dumps({"wall": 3.0}))
    assert refused.returncode != 0
    assert "cannot resume" in refused.stderr and '{"wall":2.0} there' in refused.stderr


def test_rerun_of_a_finished_conversion_is_a_no_op(clean: Path, script: Path, tmp_path: Path) -> None:
    out = tmp_path / clean.name
    assert run_writer(script, out).returncode == 0
    before = tree_bytes(out)
    again = run_writer(script, out)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["written"] == 0
    assert tree_bytes(out) == before
    with pytest.raises(StoreError, match="other settings"):
        from msdpn_data.store import StoreWriter
        StoreWriter.open(out, dataset="crash-test", depth_units="m", depth_range=(0.1, 20.0),
                         command="x", options={"wall": 9.0})
