"""``msdpn-data merge``: stores converted separately (a sequence each, HDF5 and zarr) join into the
store one conversion of all the sequences gives, all but the two attributes that say how it was
made; incompatible stores are refused in one line naming both."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import pytest
from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.store import open_store
from msdpn_data.testing.stores import make_store
from msdpn_test_helpers import kitti_nclt as fx
from msdpn_test_helpers.compare import assert_same, content

SEQUENCES = ("00", "01", "11")
HOW_MADE = ("command", "options")  # the root attributes a merged store records differently


def run(*args: str):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def stores(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One conversion of everything, and a part per sequence (01 in zarr)."""
    root = tmp_path_factory.mktemp("stores")
    src = fx.write_kitti_odometry(root / "src", {"00": 3, "01": 3, "11": 2}, missing_scan=("01", 0),
                                  clouds=fx.broken_slice_clouds({1}))
    out = {"once": root / "once.h5"}
    assert run("convert", "kitti", src, "--out", out["once"], "--no-progress").exit_code == 0
    for name in SEQUENCES:
        out[name] = root / (f"part-{name}.zarr" if name == "01" else f"part-{name}.h5")
        result = run("convert", "kitti", src, "--sequences", name, "--out", out[name], "--no-progress")
        assert result.exit_code == 0, result.output
    return out


def without(c: dict[str, object], keys: tuple[str, ...]) -> dict[str, object]:
    return c | {"/": {k: v for k, v in c["/"].items() if k not in keys}}  # type: ignore[union-attr]


@pytest.mark.parametrize("suffix", ["h5", "zarr"])
def test_merge_equals_converting_at_once(stores: dict[str, Path], tmp_path: Path, suffix: str) -> None:
    parts = [stores[name] for name in SEQUENCES]
    out = tmp_path / f"all.{suffix}"
    result = run("merge", *parts, "--out", out)
    assert result.exit_code == 0, result.output
    assert result.stdout == f"{out}: 7 frames in 3 sequences, merged from 3 stores\n"
    merged, once = content(out), content(stores["once"])
    assert_same(without(merged, HOW_MADE), without(once, HOW_MADE))  # every array, flag and attribute
    root = merged["/"]
    assert root["summary"] == {"frames": 7, "skipped": {"no Velodyne scan for the image": 1},
                               "skipped_by_sequence": {"01": {"no Velodyne scan for the image": 1}}}
    assert root["command"] == f"msdpn-data merge {' '.join(map(str, parts))} --out {out}"
    assert [e["store"] for e in root["options"]["merged"]] == [str(p) for p in parts]
    assert [e["options"]["sequences"] for e in root["options"]["merged"]] == [["00"], ["01"], ["11"]]
    assert root["options"]["merged"][1]["command"] == open_store(parts[1]).attrs_all["command"]
    assert run("verify", out).exit_code == 0
    assert open_store(out).table.flags.sum() == 3  # frame 1 of each sequence


def test_merges_of_merges_and_the_order_of_the_parts(stores: dict[str, Path], tmp_path: Path) -> None:
    first = tmp_path / "00-01.h5"
    assert run("merge", stores["00"], stores["01"], "--out", first).exit_code == 0
    nested = tmp_path / "nested.h5"
    assert run("merge", first, stores["11"], "--out", nested).exit_code == 0
    direct = tmp_path / "direct.h5"
    assert run("merge", stores["00"], stores["01"], stores["11"], "--out", direct).exit_code == 0
    assert_same(without(content(nested), ("command",)), without(content(direct), ("command",)))
    backwards = tmp_path / "backwards.zarr"
    assert run("merge", stores["11"], first, "--out", backwards).exit_code == 0
    assert list(open_store(backwards).sequences) == ["11", "00", "01"]


def test_incompatible_stores_are_refused_naming_both(stores: dict[str, Path], tmp_path: Path, one_line_error) -> None:
    out = tmp_path / "out.h5"
    one_line_error(run("merge", stores["00"], stores["once"], "--out", out),
                   f"{stores['once']}: sequence 00 is also in {stores['00']}")
    synthetic = make_store(tmp_path / "synthetic.h5", frames=2)
    one_line_error(run("merge", stores["00"], synthetic, "--out", out),
                   f"{synthetic}: cannot merge with {stores['00']}: dataset \"synthetic\" here, \"kitti-odometry\" there")
    metres = make_store(tmp_path / "metres.h5", frames=2)
    millimetres = make_store(tmp_path / "mm.zarr", frames=2, depth_units="mm")
    one_line_error(run("merge", metres, millimetres, "--out", out),
                   f"{millimetres}: cannot merge with {metres}: depth_units \"mm\" here, \"m\" there")
    newer = tmp_path / "newer.h5"
    shutil.copy(stores["11"], newer)
    with h5py.File(newer, "r+") as f:
        f.attrs["schema_version"] = 2  # a native integer attribute, as the store keeps numbers
    one_line_error(run("merge", stores["00"], newer, "--out", out),
                   f"{newer}: cannot merge with {stores['00']}: schema_version 2 here, 1 there")
    one_line_error(run("merge", stores["00"], tmp_path / "missing.h5", "--out", out), "missing.h5: no such store")
    one_line_error(run("merge", stores["00"], stores["11"], "--out", stores["01"]),
                   f"{stores['01']}: already exists")
    assert not out.exists() and not (tmp_path / "out.h5.partial").exists()


def test_a_failed_merge_leaves_nothing_behind(stores: dict[str, Path], tmp_path: Path, one_line_error) -> None:
    damaged = tmp_path / "damaged.h5"
    shutil.copy(stores["11"], damaged)
    with h5py.File(damaged, "r+") as f:
        d = f["sequences/11/rgb"]
        _, raw = d.id.read_direct_chunk((1, 0, 0, 0))
        d.id.write_direct_chunk((1, 0, 0, 0), raw[: len(raw) // 2])
    out = tmp_path / "out.zarr"
    one_line_error(run("merge", stores["00"], damaged, "--out", out), "damaged.h5: frame 1 (11/000001): cannot read rgb")
    assert not out.exists() and not (tmp_path / "out.zarr.partial").exists()
