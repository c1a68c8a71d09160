"""A multi-line LiDAR in the store (a sequence's ``lidar``, ``lidar_depth``, ``lidar_ring``): written,
read, copied, merged and verified on both backends; refused where it does not fit."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from msdpn_core.lines import NO_RING
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform
from msdpn_data import StoreWriter, open_store
from msdpn_data.store import StoreError, copy_store, merge_stores
from msdpn_data.store.verify import verify_store
from msdpn_data.testing.stores import rig
from msdpn_test_helpers.compare import assert_same, content

SIZE = (12, 16)
RINGS = {"lasers": 64, "rings": True, "slice": "rings", "source": "unit test",
         "lidar_to_camera": RigidTransform(np.eye(3), np.array([0.0, 0.1, 0.0])).matrix.tolist()}
NO_RINGS = RINGS | {"rings": False, "slice": "pitch-bins", "lidar_to_camera": None}


def lidar_frames(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        depth = np.where(rng.random(SIZE) < 0.3, rng.uniform(1.0, 9.0, SIZE), 0.0).astype(np.float32)
        ring = np.where(depth > 0, rng.integers(0, 64, SIZE), NO_RING).astype(np.uint8)
        yield f"f{k}", depth, ring


def write(path: Path, **kw) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """A store of three sequences: rings known, rings unknown, no LiDAR."""
    camera, t = rig(SIZE)
    frames = list(lidar_frames(5))
    scan = LaserScan(np.linspace(1.0, 5.0, 20, dtype=np.float32), -1.0, 0.1, 0.05, 8.0)
    with StoreWriter.open(path, dataset="unit", depth_units="m", depth_range=(0.1, 80.0), command="x",
                          options={}, batch_frames=2, **kw) as w:
        w.add_sequence("rings", camera=camera, laser_to_camera=t, provenance={}, lidar=RINGS)
        w.add_sequence("pitch", camera=camera, laser_to_camera=t, provenance={}, lidar=NO_RINGS)
        w.add_sequence("plain", camera=camera, laser_to_camera=t, provenance={})
        rgb = np.zeros((*SIZE, 3), np.uint8)
        for i, (key, depth, ring) in enumerate(frames):
            common = dict(key=key, rgb=rgb, depth=depth, scan=scan, timestamp=float(i), split="val")
            w.add_frame("rings", **common, lidar_depth=depth, lidar_ring=ring)
            w.add_frame("pitch", **common, lidar_depth=depth)
            w.add_frame("plain", **common)
    return frames


@pytest.mark.parametrize("suffix", ["h5", "zarr"])
def test_lidar_round_trips_copies_and_merges(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"s.{suffix}"
    frames = write(path)
    store = open_store(path)
    assert store.sequences["rings"].lidar == RINGS and store.sequences["plain"].lidar is None
    assert store.sequences["rings"].lidar_to_camera.allclose(RigidTransform.from_matrix(np.array(RINGS["lidar_to_camera"])))
    assert store.sequences["pitch"].lidar_to_camera is None
    for frame in store:
        key, depth, ring = next(f for f in frames if f[0] == frame.key)
        if frame.sequence == "plain":
            assert frame.lidar_depth is None and frame.lidar_ring is None
            continue
        np.testing.assert_allclose(frame.lidar_depth, depth, atol=5e-4)  # millimetres, as the depth
        if frame.sequence == "rings":
            np.testing.assert_array_equal(frame.lidar_ring, ring)
        else:
            assert frame.lidar_ring is None
    assert verify_store(path)[1] == []
    other = tmp_path / ("c.zarr" if suffix == "h5" else "c.h5")
    copy_store(path, other)
    assert_same(content(other), content(path))
    assert "sequences/rings/lidar_ring" in content(path) and "sequences/pitch/lidar_ring" not in content(path)
    merged = tmp_path / f"m.{suffix}"
    merge_stores([path], merged, command="merge")
    assert [f.lidar_ring is None for f in open_store(merged)] == [f.lidar_ring is None for f in store]


def test_verify_finds_a_damaged_lidar_frame(tmp_path: Path) -> None:
    path = tmp_path / "s.zarr"
    write(path)
    chunks = path / "sequences" / "rings" / "lidar_ring" / "c"
    shutil.copy(chunks / "1" / "0" / "0", chunks / "0" / "0" / "0")  # frame 1's rings in frame 0's place
    problems = verify_store(path)[1]
    assert problems == ["frame 0 (rings/f0): checksum mismatch in lidar"]


def test_lidar_that_does_not_fit_is_refused(tmp_path: Path) -> None:
    camera, t = rig(SIZE)
    _, depth, ring = next(lidar_frames(1))
    scan = LaserScan(np.ones(4, np.float32), 0.0, 0.1, 0.05, 8.0)
    rgb = np.zeros((*SIZE, 3), np.uint8)
    with StoreWriter.open(tmp_path / "s.h5", dataset="unit", depth_units="m", depth_range=(0.1, 80.0),
                          command="x", options={}) as w:
        for bad, message in (({"lasers": 64}, "lidar must be a mapping of lasers"),
                             (RINGS | {"slice": "every-other"}, "slice one of rings, pitch-bins"),
                             (RINGS | {"lasers": 300}, "lasers must be an integer")):
            with pytest.raises(StoreError, match=message):
                w.add_sequence("x", camera=camera, laser_to_camera=t, provenance={}, lidar=bad)
        w.add_sequence("rings", camera=camera, laser_to_camera=t, provenance={}, lidar=RINGS)
        w.add_sequence("plain", camera=camera, laser_to_camera=t, provenance={})
        with pytest.raises(StoreError, match="another lidar"):
            w.add_sequence("rings", camera=camera, laser_to_camera=t, provenance={}, lidar=NO_RINGS)
        common = dict(rgb=rgb, depth=depth, scan=scan, timestamp=0.0, split="val")
        with pytest.raises(StoreError, match="added without lidar"):
            w.add_frame("plain", key="a", **common, lidar_depth=depth)
        with pytest.raises(StoreError, match="needs lidar_depth and lidar_ring"):
            w.add_frame("rings", key="b", **common, lidar_depth=depth)
        with pytest.raises(StoreError, match="lidar_ring is int64"):
            w.add_frame("rings", key="c", **common, lidar_depth=depth, lidar_ring=ring.astype(np.int64))
        with pytest.raises(StoreError, match="lidar_depth is float32 \\(6, 8\\)"):
            w.add_frame("rings", key="d", **common, lidar_depth=depth[:6, :8], lidar_ring=ring)
        w.add_frame("rings", key="e", **common, lidar_depth=depth, lidar_ring=ring)
        w.add_frame("plain", key="e", **common)
