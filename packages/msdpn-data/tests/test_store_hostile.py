"""Crafted stores, as a stranger could send them: each is refused with one line before a byte of
its bulk is read, and a refused ``copy`` or ``merge`` leaves nothing behind."""

from __future__ import annotations

import json
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.store import StoreError, open_store
from msdpn_data.testing.stores import make_store
from msdpn_test_helpers.compare import files_holding

BOMB = 2**31  # frames or elements a 42 KB file declares: 16 GiB of float64
SECRET = b"SECRET-of-the-user-who-copies-this-store"
#: Address space a refused command may use: well below what a crafted array declares.
MEMORY_CAP = 4 * 2**30


def run(*args: str):
    return CliRunner().invoke(main, [*args])


def small_store(path: Path) -> Path:
    return make_store(path, frames=2, size=(8, 8), beams=8)


def run_capped(*args: str) -> subprocess.CompletedProcess[str]:
    """``msdpn-data ARGS`` in a process that cannot allocate gigabytes (a hang guard too)."""
    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))

    return subprocess.run([sys.executable, "-m", "msdpn_data.cli", *args], capture_output=True,
                          text=True, preexec_fn=cap, timeout=120)


def assert_one_line(result: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert result.returncode == 1, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def zarr_meta(array: Path) -> dict:
    return json.loads((array / "zarr.json").read_text())


def set_zarr_meta(array: Path, meta: dict) -> None:
    (array / "zarr.json").write_text(json.dumps(meta))


def test_a_metadata_bomb_is_refused_before_it_is_read(tmp_path: Path) -> None:
    h5 = small_store(tmp_path / "bomb.h5")
    with h5py.File(h5, "r+") as f:
        del f["sequences/seq-0/timestamp"]
        f.create_dataset("sequences/seq-0/timestamp", shape=(BOMB,), dtype="f8")  # never written
    assert h5.stat().st_size < 64_000
    zstore = small_store(tmp_path / "bomb.zarr")
    array = zstore / "sequences/seq-0/timestamp"
    meta = zarr_meta(array)
    meta["shape"] = [BOMB]
    meta["chunk_grid"]["configuration"]["chunk_shape"] = [BOMB]
    set_zarr_meta(array, meta)
    for path in (h5, zstore):
        for command in ("info", "verify"):
            assert_one_line(run_capped(command, str(path)),
                            f"{path}: sequence seq-0: timestamp is ({BOMB},), expected (2,)")


def test_a_frame_count_the_store_does_not_hold_is_refused(tmp_path: Path) -> None:
    """num_frames and every shape agree on 2**31 frames, but the file holds 2 frames' chunks."""
    h5 = small_store(tmp_path / "many.h5")
    with h5py.File(h5, "r+") as f:
        g = f["sequences/seq-0"]
        g.attrs["num_frames"] = np.int64(BOMB)
        del g["rgb"]
        g.create_dataset("rgb", shape=(BOMB, 8, 8, 3), dtype="u1", chunks=(1, 8, 8, 3))
    zstore = small_store(tmp_path / "many.zarr")
    group = zstore / "sequences/seq-0"
    attrs = zarr_meta(group)
    attrs["attributes"]["num_frames"] = BOMB
    set_zarr_meta(group, attrs)
    meta = zarr_meta(group / "rgb")
    meta["shape"][0] = BOMB
    set_zarr_meta(group / "rgb", meta)
    for path, held in ((h5, 0), (zstore, 2)):
        assert_one_line(run_capped("info", str(path)),
                        f"rgb is ({BOMB}, 8, 8, 3) in {BOMB} chunks, of which the store holds {held}")


def test_a_frame_larger_than_any_store_holds_is_refused(tmp_path: Path) -> None:
    h5 = small_store(tmp_path / "wide.h5")
    with h5py.File(h5, "r+") as f:
        g = f["sequences/seq-0"]
        del g["scan_ranges"]
        g.create_dataset("scan_ranges", shape=(2, 2**29), dtype="f4", chunks=(1, 2**20))
    with pytest.raises(StoreError, match=r"scan_ranges is \(2, 536870912\): 2147483648 bytes a frame, "
                                         r"more than the 1073741824"):
        open_store(h5)


def external_storage(tmp_path: Path) -> tuple[Path, Path]:
    """A store whose key_utf8 is HDF5 external storage: the bytes of a local file."""
    secret = tmp_path / "secret.txt"
    secret.write_bytes(SECRET)
    h5 = small_store(tmp_path / "external.h5")
    with h5py.File(h5, "r+") as f:
        g = f["sequences/seq-0"]
        size = g["key_utf8"].shape[0]
        del g["key_utf8"]
        g.create_dataset("key_utf8", shape=(size,), dtype="u1", external=[(str(secret), 0, size)])
    assert SECRET not in h5.read_bytes()
    return h5, secret


def test_external_storage_is_refused_and_never_copied(tmp_path: Path, one_line_error) -> None:
    h5, secret = external_storage(tmp_path)
    needle = SECRET[:6]  # what the first key would show
    info = run("info", str(h5))
    one_line_error(info, f"{h5}: sequences/seq-0/key_utf8 keeps its data in the external file "
                         f"{str(secret)!r}")
    out = tmp_path / "out"
    out.mkdir()
    for args in (["copy", str(h5), str(out / "copy.h5")], ["copy", str(h5), str(out / "copy.zarr")],
                 ["merge", str(h5), "--out", str(out / "merged.h5")], ["verify", str(h5)]):
        result = run(*args)
        one_line_error(result, "keeps its data in the external file")
        assert needle.decode() not in result.output
    assert list(out.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["external.h5", "out", "secret.txt"]
    assert files_holding(tmp_path, needle) == [secret]


def test_external_links_and_virtual_datasets_are_refused(tmp_path: Path) -> None:
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["timestamp"] = np.arange(2, dtype="f8")
    linked = small_store(tmp_path / "linked.h5")
    with h5py.File(linked, "r+") as f:
        del f["sequences/seq-0/timestamp"]
        f["sequences/seq-0/timestamp"] = h5py.ExternalLink(str(other), "/timestamp")
    with pytest.raises(StoreError, match=r"sequences/seq-0/timestamp is an external link to .*other\.h5"):
        open_store(linked)
    virtual = small_store(tmp_path / "virtual.h5")
    with h5py.File(virtual, "r+") as f:
        del f["sequences/seq-0/timestamp"]
        layout = h5py.VirtualLayout(shape=(2,), dtype="f8")
        layout[:] = h5py.VirtualSource(str(other), "timestamp", shape=(2,))
        f["sequences/seq-0"].create_virtual_dataset("timestamp", layout)
    with pytest.raises(StoreError, match=r"sequences/seq-0/timestamp is a virtual dataset"):
        open_store(virtual)


def test_a_link_out_of_a_zarr_store_is_refused(tmp_path: Path, one_line_error) -> None:
    secret = tmp_path / "secret.bin"
    secret.write_bytes(SECRET)
    zstore = small_store(tmp_path / "linked.zarr")
    [chunk] = (zstore / "sequences/seq-0/key_utf8").rglob("c/*")
    chunk.unlink()
    chunk.symlink_to(secret)
    one_line_error(run("info", str(zstore)), "sequences/seq-0/key_utf8/c/0 is a symbolic link")
    out = tmp_path / "out"
    out.mkdir()
    one_line_error(run("copy", str(zstore), str(out / "copy.h5")), "is a symbolic link")
    assert list(out.iterdir()) == [] and files_holding(out, SECRET[:6]) == []

    frames = small_store(tmp_path / "frames.zarr")  # a frame's row of chunks, and a chunk file
    rows = frames / "sequences/seq-0/rgb/c"
    shutil.move(rows / "1", tmp_path / "row")
    (rows / "1").symlink_to(tmp_path / "row")
    with pytest.raises(StoreError, match=r"sequences/seq-0/rgb/c/1 is a symbolic link"):
        open_store(frames)
    (rows / "1").unlink()
    shutil.move(tmp_path / "row", rows / "1")
    chunk = rows / "1/0/0/0"
    shutil.move(chunk, tmp_path / "chunk")
    chunk.symlink_to(tmp_path / "chunk")
    with open_store(frames) as store:
        assert store.read(0, ("rgb",))["rgb"].shape == (8, 8, 3)
        with pytest.raises(StoreError, match=r"rgb/c/1/0/0/0 is a symbolic link"):
            store.read(1, ("rgb",))


def test_a_sequence_name_the_writer_refuses_is_refused(tmp_path: Path) -> None:
    h5 = small_store(tmp_path / "names.h5")
    with h5py.File(h5, "r+") as f:
        f.move("sequences/seq-0", "sequences/.hidden")
        f.attrs["sequences"] = np.array([".hidden"], dtype=h5py.string_dtype())
    with pytest.raises(StoreError, match=r"names\.h5: sequence name '\.hidden' is not a valid name"):
        open_store(h5)


def test_copy_and_merge_refuse_a_frame_that_fails_its_checksum(tmp_path: Path, one_line_error) -> None:
    h5 = make_store(tmp_path / "flipped.h5", frames=4)
    with h5py.File(h5, "r") as f:
        info = f["sequences/seq-0/depth"].id.get_chunk_info(2)
    with open(h5, "r+b") as fh:  # a byte of the last literal run: still a valid Blosc chunk
        fh.seek(info.byte_offset + info.size - 1)
        byte = fh.read(1)
        fh.seek(info.byte_offset + info.size - 1)
        fh.write(bytes([byte[0] ^ 0x01]))
    out = tmp_path / "out"
    out.mkdir()
    for args in (["copy", str(h5), str(out / "copy.zarr")],
                 ["merge", str(h5), "--out", str(out / "merged.h5")]):
        one_line_error(run(*args), f"{h5}: frame 2 (seq-0/000002): checksum mismatch in depth")
    assert list(out.iterdir()) == []

