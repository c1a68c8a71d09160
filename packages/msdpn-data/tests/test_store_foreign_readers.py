"""A store other people's tools can open: plain h5py (+ hdf5plugin for Blosc, nothing for a
``--codec gzip`` copy) in a process that never imports msdpn reads every array and attribute as
``open_store`` gives them; HDF5 attributes are native where a value allows."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_data.cli import main
from msdpn_data.store import open_store
from msdpn_data.store.hdf5 import JSON_SUFFIX, read_attrs, write_attrs
from msdpn_data.store.schema import canonical_json
from msdpn_test_helpers import kitti_nclt as fx
from msdpn_test_helpers import sweeps
from msdpn_test_helpers.compare import assert_same, content

COMMITTED, _ = sweeps.real_samples(__file__)
DOCS = Path(__file__).resolve().parents[3] / "docs" / "store.md"

#: Reads every dataset and attribute of an HDF5 store with h5py alone (and hdf5plugin when asked),
#: into an .npz of arrays and a JSON of attributes; prints the msdpn modules it loaded (none).
#: Those already there at start-up are not the reader's: msdpn-ros's .pth hook (standard library
#: only) imports msdpn_ros.system in every interpreter of the venv.
PLAIN_READER = r"""
import json, sys
at_start = set(sys.modules)
import h5py, numpy as np
if sys.argv[3] == "plugin":
    import hdf5plugin
arrays, attrs = {}, {}
def plain(v):
    if isinstance(v, np.ndarray):
        return [plain(x) for x in v.tolist()]
    if isinstance(v, bytes):
        return v.decode()
    return v.item() if isinstance(v, np.generic) else v
def visit(name, node):
    if isinstance(node, h5py.Dataset):
        arrays[name] = node[()]
with h5py.File(sys.argv[1], "r") as f:
    f.visititems(visit)
    for node in ["/", *(f"sequences/{s}" for s in f["sequences"])]:
        attrs[node] = {k.removesuffix(".json"): json.loads(v) if k.endswith(".json") else plain(v)
                       for k, v in f[node].attrs.items()}
np.savez(sys.argv[2] + ".npz", **{k.replace("/", "|"): v for k, v in arrays.items()})
with open(sys.argv[2] + ".json", "w") as fh:
    json.dump(attrs, fh)
print(json.dumps({"msdpn": sorted(m for m in set(sys.modules) - at_start if m.startswith("msdpn")),
                  "hdf5plugin": "hdf5plugin" in sys.modules}))
"""


def plain_read(store: Path, out: Path, *, plugin: bool) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
    """Every array and attribute of ``store`` read by :data:`PLAIN_READER` in a fresh interpreter
    (``HDF5_PLUGIN_PATH`` pointing at an empty folder, so only hdf5plugin can bring a filter)."""
    empty = out.parent / "no-plugins"
    empty.mkdir(exist_ok=True)
    done = subprocess.run([sys.executable, "-c", PLAIN_READER, str(store), str(out), "plugin" if plugin else "none"],
                          capture_output=True, text=True, timeout=120,
                          env=os.environ | {"HDF5_PLUGIN_PATH": str(empty)})
    assert done.returncode == 0, done.stderr
    loaded = json.loads(done.stdout)
    assert loaded == {"msdpn": [], "hdf5plugin": plugin}
    with np.load(str(out) + ".npz") as npz:
        arrays = {k.replace("|", "/"): npz[k] for k in npz.files}
    return arrays, json.loads(Path(str(out) + ".json").read_text())


@pytest.fixture(scope="module")
def kitti_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The committed real KITTI sweep, twice, with synthetic images, converted to HDF5."""
    tmp = tmp_path_factory.mktemp("foreign")
    images = []
    for i in range(2):
        images.append(tmp / f"image-{i}.png")
        cv2.imwrite(str(images[-1]), fx.noise_image(*fx.KITTI_SIZE, seed=i))
    sweep = COMMITTED / "0000000000.bin.gz"
    src = sweeps.lay_out_kitti_raw(tmp / "src", COMMITTED, images, [sweep, sweep])
    out = tmp / "kitti.h5"
    result = CliRunner().invoke(main, ["convert", "kitti", str(src), "--out", str(out), "--no-progress"])
    assert result.exit_code == 0, result.output
    return out


def assert_reads_as_open_store(arrays: dict[str, np.ndarray], attrs: dict[str, dict], store_path: Path) -> None:
    """What a plain reader got equals, array by array and attribute by attribute, what
    ``open_store`` gives."""
    with open_store(store_path) as store:
        assert canonical_json(attrs["/"]) == canonical_json(store.attrs_all)
        for name, info in store.sequences.items():
            g = f"sequences/{name}"
            index = store.indices(sequence=name)
            beams, params = store.scan_meta(name)
            assert attrs[g]["num_frames"] == info.num_frames == len(index)
            assert attrs[g]["camera"]["width"] == info.camera.width and attrs[g]["gravity"] == list(info.gravity)
            np.testing.assert_array_equal(arrays[f"{g}/scan_beams"], beams)
            np.testing.assert_array_equal(arrays[f"{g}/scan_params"], params)
            np.testing.assert_array_equal(arrays[f"{g}/checksum"], store.checksums(name))
            np.testing.assert_array_equal(arrays[f"{g}/timestamp"], store.table.timestamp[index])
            np.testing.assert_array_equal(arrays[f"{g}/flags"], store.table.flags[index])
            splits = [attrs["/"]["splits"][c] for c in arrays[f"{g}/split"]]
            assert splits == list(store.table.split[index])
            off, raw = arrays[f"{g}/key_offsets"], arrays[f"{g}/key_utf8"].tobytes()
            assert [raw[off[k]:off[k + 1]].decode() for k in range(len(index))] == list(store.table.key[index])
            for k, i in enumerate(index):
                frame = store.read(int(i), ("rgb", "depth_mm", "scan"))
                np.testing.assert_array_equal(arrays[f"{g}/rgb"][k], frame["rgb"])
                np.testing.assert_array_equal(arrays[f"{g}/depth"][k], frame["depth_mm"])
                np.testing.assert_array_equal(arrays[f"{g}/scan_ranges"][k, : beams[k]], frame["scan"].ranges)
                assert np.isnan(arrays[f"{g}/scan_ranges"][k, beams[k]:]).all()
        expected = {f"sequences/{s}/{a}" for s in store.sequences
                    for a in ("rgb", "depth", "scan_ranges", "scan_beams", "scan_params", "timestamp", "split",
                              "key_offsets", "key_utf8", "checksum", "flags")}
        assert set(arrays) == expected


def test_plain_h5py_with_hdf5plugin_reads_a_converted_store(kitti_store: Path, tmp_path: Path) -> None:
    arrays, attrs = plain_read(kitti_store, tmp_path / "plain", plugin=True)
    assert_reads_as_open_store(arrays, attrs, kitti_store)


def test_without_hdf5plugin_the_blosc_frames_do_not_read(kitti_store: Path, tmp_path: Path) -> None:
    """The reason for hdf5plugin and for ``--codec gzip``: HDF5 alone has no Blosc filter."""
    empty = tmp_path / "no-plugins"
    empty.mkdir()
    code = "import sys, h5py; h5py.File(sys.argv[1], 'r')['sequences/2011_09_26_drive_0001/rgb'][0]"
    done = subprocess.run([sys.executable, "-c", code, str(kitti_store)], capture_output=True, text=True,
                          timeout=60, env=os.environ | {"HDF5_PLUGIN_PATH": str(empty)})
    assert done.returncode != 0 and "read" in done.stderr


def test_a_gzip_copy_needs_nothing_beyond_h5py(kitti_store: Path, tmp_path: Path) -> None:
    gz = tmp_path / "kitti-gzip.h5"
    result = CliRunner().invoke(main, ["copy", str(kitti_store), str(gz), "--codec", "gzip"])
    assert result.exit_code == 0, result.output
    with h5py.File(gz, "r") as f:
        rgb = f["sequences/2011_09_26_drive_0001/rgb"]
        assert rgb.compression == "gzip" and rgb.chunks == (1, *rgb.shape[1:])
    arrays, attrs = plain_read(gz, tmp_path / "plain", plugin=False)
    assert_reads_as_open_store(arrays, attrs, gz)
    assert_same(content(gz), content(kitti_store))  # msdpn's reader reads both codecs alike
    verified = CliRunner().invoke(main, ["verify", str(gz)])
    assert verified.exit_code == 0, verified.output


def test_a_gzip_zarr_copy_reads_back_the_same(kitti_store: Path, tmp_path: Path) -> None:
    gz = tmp_path / "kitti-gzip.zarr"
    result = CliRunner().invoke(main, ["copy", str(kitti_store), str(gz), "--codec", "gzip"])
    assert result.exit_code == 0, result.output
    meta = json.loads((gz / "sequences/2011_09_26_drive_0001/rgb/zarr.json").read_text())
    assert [c["name"] for c in meta["codecs"]] == ["bytes", "gzip"]
    assert_same(content(gz), content(kitti_store))


def test_attributes_are_native_where_a_value_allows(kitti_store: Path) -> None:
    with h5py.File(kitti_store, "r") as f:
        root, seq = f.attrs, f["sequences/2011_09_26_drive_0001"].attrs
        assert root["dataset"] == "kitti-raw" and root["format"] == "msdpn-store"
        assert isinstance(root["schema_version"], np.integer) and root["schema_version"] == 1
        assert root["depth_range"].dtype == np.float64 and list(root["depth_range"]) == [0.1, 120.0]
        assert list(root["sequences"]) == ["2011_09_26_drive_0001"] and root["complete"] == np.True_
        assert isinstance(seq["num_frames"], np.integer) and seq["gravity"].dtype == np.float64
        assert json.loads(root["options" + JSON_SUFFIX])["layout"] == "raw"  # a mapping: JSON text
        assert "camera.json" in seq and "laser_to_camera.json" in seq and "provenance.json" in seq


@pytest.mark.parametrize("value", [
    "text", "", 0, -7, 2**63 - 1, 0.1, 5.0, True, False, [0.1, 120.0], [1, 2, 3], ["a", "b"],
    [], [1, 2.5], [True, False], ["a", 1], [[1.0, 0.0], [0.0, 1.0]], {"a": [1, {"b": None}]}, None, 2**70,
])
def test_attributes_read_back_as_written(value: object, tmp_path: Path) -> None:
    """Native or JSON, a value reads back as the same JSON value (ints stay ints, floats floats),
    and setting it again in the other form leaves one attribute of that name."""
    with h5py.File(tmp_path / "a.h5", "w") as f:
        write_attrs(f, {"v": {"first": "a mapping, kept as JSON"}})
        write_attrs(f, {"v": value})
        assert canonical_json(read_attrs(f)["v"]) == canonical_json(value)
        assert len([k for k in f.attrs if k.removesuffix(JSON_SUFFIX) == "v"]) == 1


def test_store_md_opens_with_a_plain_reader_that_runs(kitti_store: Path) -> None:
    """docs/store.md's first code block (h5py + hdf5plugin, no msdpn) runs on a converted store
    and prints what open_store holds."""
    text = DOCS.read_text()
    block = re.search(r"<!-- worked-example: plain-h5py -->\n```python\n(.*?)```", text, flags=re.S)
    assert block is not None and text.index("```") > text.index("<!-- worked-example: plain-h5py -->")
    code = block.group(1)
    assert "msdpn" not in code.replace("msdpn-store", "") and len(code.strip().splitlines()) <= 12
    done = subprocess.run([sys.executable, "-c", code.replace('"kitti.h5"', repr(str(kitti_store)))],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    with open_store(kitti_store) as store:
        frame = store[0]
        assert done.stdout.split() == [
            "kitti-raw", frame.sequence, str(frame.camera.width), str(frame.camera.height),
            str(int(np.count_nonzero(frame.depth))), str(len(frame.scan.ranges)),
        ]
