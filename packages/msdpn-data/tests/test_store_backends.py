"""HDF5 and zarr hold the same content: convert one to the other and compare everything."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from msdpn_data.store import StoreError, copy_store, open_store
from msdpn_data.testing.stores import make_store
from msdpn_test_helpers.compare import assert_same, content


def test_hdf5_to_zarr_and_back_is_identical(tmp_path: Path) -> None:
    h5 = make_store(tmp_path / "a.h5", frames=5, sequences=2, size=(10, 14))
    zr = copy_store(h5, tmp_path / "b.zarr")
    back = copy_store(zr, tmp_path / "c.h5")
    assert open_store(zr).backend == "zarr" and (tmp_path / "b.zarr").is_dir()
    assert_same(content(h5), content(zr))
    assert_same(content(h5), content(back))
    assert back.read_bytes() == h5.read_bytes()  # same writer, same content: same file
    for i in range(len(open_store(h5))):
        x, y = open_store(h5)[i], open_store(zr)[i]
        np.testing.assert_array_equal(x.rgb, y.rgb)
        np.testing.assert_array_equal(x.depth, y.depth)
        np.testing.assert_array_equal(x.scan.ranges, y.scan.ranges)
        assert (x.key, x.split, x.timestamp, x.camera) == (y.key, y.split, y.timestamp, y.camera)


def test_backend_flag_overrides_the_suffix(tmp_path: Path) -> None:
    path = make_store(tmp_path / "store.bin", frames=2, backend="zarr")
    assert path.is_dir() and open_store(path).backend == "zarr"
    assert open_store(make_store(tmp_path / "plain", frames=2)).backend == "hdf5"
    with pytest.raises(StoreError, match="already exists"):
        copy_store(path, path)
    with pytest.raises(StoreError, match="unknown backend 'n5'"):
        make_store(tmp_path / "x", backend="n5")


def test_zarr_fast_frame_reads_match_zarr_itself(tmp_path: Path) -> None:
    import zarr

    path = make_store(tmp_path / "z.zarr", frames=3, size=(9, 11))
    store = open_store(path)
    root = zarr.open_group(str(path), mode="r")
    for i in range(3):
        d = store.read(i, ("rgb", "depth_mm"))
        np.testing.assert_array_equal(d["rgb"], root["sequences/seq-0/rgb"][i])
        np.testing.assert_array_equal(d["depth_mm"], root["sequences/seq-0/depth"][i])
    assert store._reader()._fast["sequences/seq-0/rgb"] is not None  # the fast path was taken


@pytest.mark.parametrize("backend", ["hdf5", "zarr"])
def test_each_chunk_keeps_the_smaller_of_shuffled_and_plain(tmp_path: Path, backend: str) -> None:
    """Sparse depth (a projected LiDAR) is stored unshuffled, dense depth shuffled; both read
    back exactly through msdpn and (zarr) through zarr itself."""
    from msdpn_data.store import StoreWriter
    from msdpn_data.store.codec import compress_frame
    from msdpn_data.testing.stores import rig, wall_scan

    rng = np.random.default_rng(0)
    v, u = np.mgrid[0:60, 0:80]
    dense = (2.0 + 0.01 * u + 0.02 * v + rng.normal(0, 0.004, u.shape)).astype(np.float32)  # sensor noise
    sparse = np.where(rng.random((60, 80)) < 0.05, dense, 0).astype(np.float32)
    shuffle_flag = 0x01  # bit 0 of Blosc's flags byte: byte shuffle
    assert compress_frame(np.round(dense * 1000).astype(np.uint16))[2] & shuffle_flag
    assert not compress_frame(np.round(sparse * 1000).astype(np.uint16))[2] & shuffle_flag
    path = tmp_path / ("s.zarr" if backend == "zarr" else "s.h5")
    camera, laser_to_camera = rig((60, 80))
    with StoreWriter.open(path, dataset="t", depth_units="m", depth_range=(0.1, 20.0), command="t",
                          options={}) as w:
        w.add_sequence("s", camera=camera, laser_to_camera=laser_to_camera, provenance={})
        for k, depth in enumerate((dense, sparse)):
            w.add_frame("s", key=str(k), rgb=np.zeros((60, 80, 3), np.uint8), depth=depth,
                        scan=wall_scan(3.0), timestamp=float(k), split="train")
    store = open_store(path)
    for k, depth in enumerate((dense, sparse)):
        np.testing.assert_array_equal(store[k].depth, np.round(depth * 1000) / np.float32(1000))
    if backend == "zarr":
        import zarr

        root = zarr.open_group(str(path), mode="r")
        for k in range(2):
            np.testing.assert_array_equal(root["sequences/s/depth"][k], store.read(k, ("depth_mm",))["depth_mm"])


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="counts /proc/self/fd")
def test_readers_do_not_leak_file_descriptors(tmp_path: Path) -> None:
    import gc

    path = make_store(tmp_path / "fd.h5", frames=2)
    open_store(path).read(0, ("rgb",))
    gc.collect()
    before = len(list(Path("/proc/self/fd").iterdir()))
    for _ in range(20):
        open_store(path).read(1, ("rgb", "depth", "scan"))  # never closed: collected
        with open_store(path) as store:
            store.read(0, ("rgb",))
    gc.collect()
    assert len(list(Path("/proc/self/fd").iterdir())) == before
