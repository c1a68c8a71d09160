"""The store's writer and reader on both backends: values round-trip, input is validated."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform
from msdpn_data import StoreWriter, open_store
from msdpn_data.store import StoreError, StoreIncompleteError
from msdpn_data.testing.stores import make_store, rig

SIZE = (12, 16)


def open_writer(path: Path, **kw):
    args = dict(dataset="unit", depth_units="mm", depth_range=(0.1, 10.0), command="convert X",
                options={"a": 1})
    return StoreWriter.open(path, **(args | kw))


def frames(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        rgb = rng.integers(0, 256, (*SIZE, 3), dtype=np.uint8)
        depth = rng.uniform(0.2, 9.0, SIZE).astype(np.float32)
        depth[0, :4] = 0.0
        depth[1, 0] = np.nan
        beams = 30 + 5 * k  # beam count varies within the sequence
        ranges = rng.uniform(0.1, 8.0, beams).astype(np.float32)
        ranges[:3] = [np.nan, np.inf, 0.0]
        scan = LaserScan(ranges, -1.0 - 0.01 * k, 0.03, 0.05, 8.0 + k)
        yield f"f{k:03d}", rgb, depth, scan


@pytest.fixture(params=["h5", "zarr"])
def suffix(request: pytest.FixtureRequest) -> str:
    return request.param


def test_values_round_trip(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"s.{suffix}"
    camera, t = rig(SIZE)
    written = list(frames(5))
    with open_writer(path, batch_frames=2) as w:
        w.add_sequence("b", camera=camera, laser_to_camera=t, gravity=(0, 0.1, -2.0),
                       provenance={"sources": ["x"], "tool": "t"})
        w.add_sequence("a", camera=camera.resize(8, 6), laser_to_camera=RigidTransform.identity(),
                       provenance={})
        for k, (key, rgb, depth, scan) in enumerate(written):
            w.add_frame("b", key=key, rgb=rgb, depth=depth, scan=scan, timestamp=100.0 + k / 3,
                        split=["train", "val"][k % 2])
        w.skip("too dark")
        w.skip("too dark")
        assert w.has_frame("b", "f003") and not w.has_frame("b", "zzz") and not w.has_frame("a", "f003")
        assert w.summary() == {"written": 5, "frames": 5, "skipped": {"too dark": 2}}
    store = open_store(path)
    assert len(store) == 5 and list(store.sequences) == ["b", "a"]
    assert store.attrs["dataset"] == "unit" and store.attrs["depth_units"] == "mm"
    assert store.attrs["depth_range"] == (0.1, 10.0) and store.attrs["schema_version"] == 1
    assert store.sequences["a"].num_frames == 0 and store.sequences["a"].camera.width == 8
    np.testing.assert_array_equal(store.indices(split="val"), [1, 3])
    np.testing.assert_array_equal(store.indices(sequence="a"), [])
    for k, (key, rgb, depth, scan) in enumerate(written):
        f = store[k]
        assert (f.index, f.key, f.sequence, f.split) == (k, key, "b", ["train", "val"][k % 2])
        assert f.timestamp == 100.0 + k / 3
        np.testing.assert_array_equal(f.rgb, rgb)
        expected = np.where(np.isfinite(depth), depth, 0)
        assert f.depth.dtype == np.float32 and np.abs(f.depth - expected).max() <= 0.0005 + 1e-6
        assert f.depth[1, 0] == 0 and np.all(f.depth[0, :4] == 0)
        np.testing.assert_array_equal(f.scan.ranges, scan.ranges)  # NaN, inf, 0 kept as given
        assert (f.scan.angle_min, f.scan.angle_increment, f.scan.range_min, f.scan.range_max) == (
            scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max)
        assert f.camera == camera and f.laser_to_camera.allclose(t)
        np.testing.assert_allclose(f.gravity, np.array([0, 0.1, -2.0]) / np.linalg.norm([0, 0.1, -2.0]))
    assert [f.key for f in store] == [w[0] for w in written]
    assert store[-1].key == "f004" and store.locate(3) == ("b", 3)
    fast = store.read(2, ("rgb", "scan", "camera"))
    assert set(fast) == {"rgb", "scan", "camera"}
    np.testing.assert_array_equal(fast["rgb"], written[2][1])
    with pytest.raises(IndexError, match="out of range"):
        store[5]
    assert store.attrs_all["summary"] == {"frames": 5, "skipped": {"too dark": 2}}


def test_outdoor_depth_uses_uint32_millimetres(tmp_path: Path, suffix: str) -> None:
    camera, t = rig(SIZE)
    depth = np.full(SIZE, 80.1234, np.float32)
    depth[0, 0] = 4000.0
    rgb = np.zeros((*SIZE, 3), np.uint8)
    scan = LaserScan(np.ones(10, np.float32), 0.0, 0.1)
    with open_writer(tmp_path / f"o.{suffix}", depth_range=(1.0, 120.0), depth_units="m") as w:
        w.add_sequence("s", camera=camera, laser_to_camera=t, provenance={})
        w.add_frame("s", key="k", rgb=rgb, depth=depth, scan=scan, timestamp=0.0, split="test")
    store = open_store(tmp_path / f"o.{suffix}")
    assert store.attrs["depth_encoding"]["dtype"] == "uint32"
    d = store.read(0, ("depth", "depth_mm"))
    assert d["depth_mm"].dtype == np.uint32 and d["depth_mm"][1, 1] == 80123 and d["depth_mm"][0, 0] == 4_000_000
    assert abs(float(d["depth"][1, 1]) - 80.123) < 1e-5
    with open_writer(tmp_path / f"i.{suffix}") as w, pytest.raises(StoreError, match=r"frame s/k: depth 4000\.000 m exceeds the uint16"):
        w.add_sequence("s", camera=camera, laser_to_camera=t, provenance={})
        w.add_frame("s", key="k", rgb=rgb, depth=depth, scan=scan, timestamp=0.0, split="test")


def test_bad_frames_are_refused_naming_the_frame(tmp_path: Path) -> None:
    path = tmp_path / "bad.h5"
    camera, t = rig(SIZE)
    key, rgb, depth, scan = next(frames(1))
    good = dict(key=key, rgb=rgb, depth=depth, scan=scan, timestamp=1.0, split="train")
    with open_writer(path) as w:
        w.add_sequence("s", camera=camera, laser_to_camera=t, provenance={})
        cases = [
            (dict(rgb=rgb[:, :-1]), r"bad\.h5: frame s/f000: rgb is uint8 \(12, 15, 3\), expected uint8 \(12, 16, 3\)"),
            (dict(rgb=rgb.astype(np.float32)), "rgb is float32"),
            (dict(depth=depth.T), r"depth is float32 \(16, 12\)"),
            (dict(depth=-depth), "negative"),
            (dict(scan=scan.ranges), "scan must be a LaserScan"),
            (dict(timestamp=float("nan")), "timestamp"),
            (dict(split=""), "split"),
        ]
        for change, message in cases:
            with pytest.raises(StoreError, match=message):
                w.add_frame("s", **(good | change))
        with pytest.raises(StoreError, match="unknown sequence 'nope'"):
            w.add_frame("nope", **good)
        w.add_frame("s", **good)
        with pytest.raises(StoreError, match="frame s/f000: already in the store"):
            w.add_frame("s", **good)
        with pytest.raises(StoreError, match="sequence s was added before with another camera"):
            w.add_sequence("s", camera=camera.resize(8, 6), laser_to_camera=t, provenance={})
        w.add_sequence("s", camera=camera, laser_to_camera=t, provenance={})  # same values: fine
        for bad in ("a/b", "", ".x", "__x"):
            with pytest.raises(StoreError, match="not a valid name"):
                w.add_sequence(bad, camera=camera, laser_to_camera=t, provenance={})
    assert len(open_store(path)) == 1
    with pytest.raises(StoreError, match="depth_units must be 'mm' or 'm'"):
        open_writer(tmp_path / "x.h5", depth_units="cm")
    with pytest.raises(StoreError, match="options must be JSON"):
        open_writer(tmp_path / "y.h5", options={"a": object()})


def test_an_exception_leaves_the_store_incomplete_and_resumable(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"x.{suffix}"
    camera, t = rig(SIZE)
    data = list(frames(4))
    with pytest.raises(RuntimeError), open_writer(path, batch_frames=3) as w:
        w.add_sequence("s", camera=camera, laser_to_camera=t, provenance={})
        for key, rgb, depth, scan in data[:2]:
            w.add_frame("s", key=key, rgb=rgb, depth=depth, scan=scan, timestamp=0.0, split="train")
        raise RuntimeError("source broke")
    assert not path.exists()
    with pytest.raises(StoreIncompleteError, match=rf"{path.name}: incomplete store.*resume it with: convert X"):
        open_store(path)
    with open_writer(path) as w:  # the buffered frames were committed on the way out
        assert w.has_frame("s", "f000") and w.has_frame("s", "f001") and not w.has_frame("s", "f002")
        w.add_sequence("s", camera=camera, laser_to_camera=t, provenance={})
        for key, rgb, depth, scan in data[2:]:
            w.add_frame("s", key=key, rgb=rgb, depth=depth, scan=scan, timestamp=0.0, split="train")
    assert open_store(path).keys_of("s") == ["f000", "f001", "f002", "f003"]


def test_store_pickles_and_dataloader_workers_open_their_own_handles(tmp_path: Path) -> None:
    store = open_store(make_store(tmp_path / "w.h5", frames=8))
    store[0]  # the parent holds an open handle now
    clone = pickle.loads(pickle.dumps(store))
    assert clone._handle is None and clone[3].key == "000003"

    class Frames(torch.utils.data.Dataset):
        def __len__(self) -> int:
            return len(store)

        def __getitem__(self, i: int) -> torch.Tensor:
            rgb = store.read(i, ("rgb",))["rgb"]
            return torch.tensor([i, int(rgb.sum()), id(store._handle), store._pid])

    got = torch.cat(list(torch.utils.data.DataLoader(Frames(), batch_size=2, num_workers=2)))
    got = got.reshape(-1, 4).numpy()
    np.testing.assert_array_equal(got[:, 0], np.arange(8))
    np.testing.assert_array_equal(got[:, 1], [int(f.rgb.sum()) for f in store])
    import os
    assert os.getpid() not in set(got[:, 3]) and len(set(got[:, 3])) == 2


def test_two_writers_cannot_write_one_store_at_once(tmp_path: Path) -> None:
    path = tmp_path / "busy.h5"
    with open_writer(path):
        with pytest.raises(StoreError, match="another process is writing this store"):
            open_writer(path)
    assert len(open_store(path)) == 0
    with open_writer(path) as again:  # complete now: reopening is fine, and a no-op
        assert again.summary()["frames"] == 0


def test_the_writer_keeps_its_own_copy_of_a_reused_buffer(tmp_path: Path) -> None:
    path = tmp_path / "reuse.h5"
    camera, t = rig(SIZE)
    rgb = np.zeros((*SIZE, 3), np.uint8)
    depth = np.ones(SIZE, np.float32)
    scan = LaserScan(np.ones(5, np.float32), 0.0, 0.1)
    with open_writer(path) as w:
        w.add_sequence("s", camera=camera, laser_to_camera=t, provenance={})
        for k in range(3):
            rgb[...] = k  # a converter decoding into one buffer
            w.add_frame("s", key=str(k), rgb=rgb, depth=depth, scan=scan, timestamp=0.0, split="x")
    store = open_store(path)
    assert [int(f.rgb.max()) for f in store] == [0, 1, 2]
    from msdpn_data.store.verify import verify_store
    assert verify_store(path)[1] == []


def test_the_writer_refuses_foreign_files_and_other_settings(tmp_path: Path) -> None:
    foreign = tmp_path / "foreign.h5"
    foreign.write_bytes(b"something else")
    with pytest.raises(StoreError, match="foreign.h5 exists and is not a complete msdpn store"):
        open_writer(foreign)
    path = tmp_path / "p.h5"
    open_writer(path).close(complete=False)
    with pytest.raises(StoreError, match=r"cannot resume: .*backend: \"hdf5\" there, \"zarr\" now"):
        open_writer(path, backend="zarr")
    with pytest.raises(StoreError, match=r"depth_range: \[0.1,10.0\] there, \[0.1,20.0\] now"):
        open_writer(path, depth_range=(0.1, 20.0))
    with open_writer(path):
        pass
    assert len(open_store(path)) == 0


@pytest.mark.parametrize("suffix", ["h5", "zarr"])
def test_sequences_done_early_give_the_same_store(tmp_path: Path, suffix: str) -> None:
    """``sequence_done`` writes a sequence into the store being assembled at once (a conversion
    overlaps assembling with converting); the store is the one ``close`` alone writes."""
    from msdpn_test_helpers.compare import tree_bytes

    camera, t = rig(SIZE)
    stores = []
    for early in (False, True):
        path = tmp_path / str(early) / f"s.{suffix}"
        path.parent.mkdir()
        with open_writer(path, min_valid_beams=30) as w:
            for name in ("b", "a"):
                w.add_sequence(name, camera=camera, laser_to_camera=t, provenance={})
            for name, split in (("b", "test"), ("a", "train")):  # "test" sorts first, comes first
                for k, (key, rgb, depth, scan) in enumerate(frames(3, seed=ord(name))):
                    w.add_frame(name, key=key, rgb=rgb, depth=depth, scan=scan, timestamp=k, split=split)
                if early:
                    w.sequence_done(name)
                    with pytest.raises(StoreError, match=f"sequence {name} is done"):
                        w.add_frame(name, key="late", rgb=rgb, depth=depth, scan=scan, timestamp=9, split=split)
        stores.append(tree_bytes(path))
    assert stores[0] == stores[1]
    store = open_store(path)
    assert list(store.sequences) == ["b", "a"] and list(store.table.split) == ["test"] * 3 + ["train"] * 3
    assert store.table.flags.tolist() == [1, 0, 0] * 2  # 27 valid beams of 30, then 32 and 37
