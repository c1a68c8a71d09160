"""``msdpn-data verify`` / ``info`` / ``copy`` and one-line errors for bad stores."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import zarr
from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.store import StoreError, StoreWriter, open_store
from msdpn_data.store.codec import compress_frame
from msdpn_data.store.hdf5 import read_frame
from msdpn_data.testing.stores import make_store, rig


def run(*args: str):
    return CliRunner().invoke(main, [*args])


@pytest.fixture
def h5(tmp_path: Path) -> Path:
    return make_store(tmp_path / "s.h5", frames=6, sequences=2)


def test_verify_accepts_a_sound_store(h5: Path, tmp_path: Path) -> None:
    result = run("verify", str(h5))
    assert result.exit_code == 0 and "ok (12 frames in 2 sequences" in result.stdout
    z = tmp_path / "s.zarr"
    assert run("copy", str(h5), str(z)).exit_code == 0
    assert run("verify", str(z)).exit_code == 0


def test_verify_finds_flipped_bytes_in_a_chunk(h5: Path) -> None:
    with h5py.File(h5, "r") as f:
        info = f["sequences/seq-1/rgb"].id.get_chunk_info(2)  # frame 2 of seq-1 = frame 8
    with open(h5, "r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        b = fh.read(4)
        fh.seek(info.byte_offset + info.size // 2)
        fh.write(bytes(x ^ 0x5A for x in b))
    result = run("verify", str(h5))
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 2 and "frame 8 (seq-1/000002)" in lines[0] and "1 problem found" in lines[1]


def test_verify_finds_changed_values(h5: Path, tmp_path: Path) -> None:
    with h5py.File(h5, "r+") as f:
        f["sequences/seq-0/timestamp"][3] = 99.0
        d = f["sequences/seq-0/depth"]
        frame = read_frame(d, 1)
        frame[5, 5] += 1  # one millimetre, re-encoded with the store's own chunk codec
        d.id.write_direct_chunk((1, 0, 0), compress_frame(frame))
    result = run("verify", str(h5))
    assert result.exit_code == 1
    err = result.stderr
    assert "frame 1 (seq-0/000001): checksum mismatch in depth" in err
    assert "frame 3 (seq-0/000003): checksum mismatch in meta" in err
    with h5py.File(h5, "r+") as f:
        f.copy("sequences/seq-0", "sequences/stray")
    assert "sequence groups stray are not listed" in run("verify", str(h5)).stderr
    z = make_store(tmp_path / "z.zarr", frames=3)
    root = zarr.open_group(str(z), mode="r+")
    root["sequences/seq-0/scan_ranges"][2, 10] = 1.0
    result = run("verify", str(z))
    assert result.exit_code == 1 and "frame 2 (seq-0/000002): checksum mismatch in scan" in result.stderr


def test_info_reports_counts_geometry_and_scan_rows(h5: Path) -> None:
    result = run("info", "--json", str(h5))
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert info["frames"] == 12 and info["splits"] == {"test": 6, "train": 6}
    assert info["sequences"]["seq-1"]["frames"] == 6 and info["size_bytes"] == h5.stat().st_size
    seq = info["sequences"]["seq-0"]
    assert seq["camera"]["width"] == 64 and seq["scan"]["beams_max"] == 181
    # The laser is 5 cm below the camera, the wall at 3 + 0.25 k m: v = cy + fy * 0.05 / d.
    camera, _ = rig((48, 64))
    d = 3.0 + 0.25 * np.arange(6)
    for key, cam in (("stored", camera), ("paper", camera.resize(304, 228))):
        v = np.tile(np.rint(cam.cy + cam.fy * 0.05 / d), 2)
        rows = info["scan_rows"][key]
        assert rows["min_v_mean"] == pytest.approx(v.mean()) and rows["min_v_std"] == pytest.approx(v.std())
        assert rows["min_v_p10"] == pytest.approx(np.percentile(v, 10))
        assert rows["frames_without_hits"] == 0
    assert info["scan_rows"]["stored"]["beams_in_image_mean"] == 64  # one beam per column, z-buffered
    text = run("info", str(h5))
    assert text.exit_code == 0
    assert "frames    12: test 6, train 6" in text.stdout and "at 228x304" in text.stdout
    assert f"min v {info['scan_rows']['paper']['min_v_mean']:.1f} ±" in text.stdout


def test_bad_stores_give_one_line_errors(tmp_path: Path, h5: Path, one_line_error) -> None:
    one_line_error(run("info", str(tmp_path / "missing.h5")), "missing.h5: no such store")

    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(h5.read_bytes()[: h5.stat().st_size // 3])
    one_line_error(run("verify", str(truncated)), "truncated.h5: cannot be read as HDF5")

    text = tmp_path / "text.h5"
    text.write_text("not hdf5 at all\n")
    one_line_error(run("info", str(text)), "text.h5: cannot be read as HDF5")

    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    one_line_error(run("verify", str(foreign)), "foreign.h5: not an msdpn store")

    foreign_zarr = tmp_path / "foreign.zarr"
    zarr.open_group(str(foreign_zarr), mode="w").create_array("x", shape=(3,), dtype="i4")
    one_line_error(run("info", str(foreign_zarr)), "foreign.zarr: not an msdpn store")

    not_zarr = tmp_path / "empty.zarr"
    not_zarr.mkdir()
    one_line_error(run("info", str(not_zarr)), "empty.zarr: cannot be read as a zarr v3 store")

    old = tmp_path / "old.h5"
    shutil.copy(h5, old)
    with h5py.File(old, "r+") as f:
        f.attrs["schema_version"] = 99  # a native integer attribute, as the store keeps numbers
    one_line_error(run("verify", str(old)), "old.h5: schema version 99", "reads version 1")

    wrong = tmp_path / "wrong.h5"
    shutil.copy(h5, wrong)
    with h5py.File(wrong, "r+") as f:
        del f["sequences/seq-1/rgb"]
        f.create_dataset("sequences/seq-1/rgb", shape=(6, 48, 63, 3), dtype="u1")
    one_line_error(run("verify", str(wrong)), "wrong.h5: sequence seq-1: rgb is (6, 48, 63, 3), expected (6, 48, 64, 3)")

    damaged = make_store(tmp_path / "damaged.zarr", frames=5)
    (damaged / "sequences/seq-0/rgb/c/4/0/0/0").write_bytes(b"garbage, not blosc")
    with pytest.raises(StoreError, match=r"damaged\.zarr: frame 4 \(seq-0/000004\): cannot read rgb"):
        open_store(damaged)[4]
    result = run("verify", str(damaged))
    assert result.exit_code == 1 and "frame 4 (seq-0/000004): unreadable" in result.stderr

    short = make_store(tmp_path / "short.h5", frames=3)
    with h5py.File(short, "r+") as f:
        d = f["sequences/seq-0/depth"]
        _, raw = d.id.read_direct_chunk((1, 0, 0))
        d.id.write_direct_chunk((1, 0, 0), raw[: len(raw) // 2])  # a chunk cut short
    with pytest.raises(StoreError, match=r"short\.h5: frame 1 \(seq-0/000001\): cannot read depth: damaged chunk"):
        open_store(short)[1]

    incomplete = tmp_path / "inc.h5"
    camera, t = rig((8, 8))
    writer = StoreWriter.open(incomplete, dataset="d", depth_units="m", depth_range=(0.1, 5.0),
                              command="msdpn-data convert kitti --out inc.h5", options={})
    writer.add_sequence("s", camera=camera, laser_to_camera=t, provenance={})
    writer.close(complete=False)
    one_line_error(run("verify", str(incomplete)), "inc.h5: incomplete store",
                   "resume it with: msdpn-data convert kitti --out inc.h5")
