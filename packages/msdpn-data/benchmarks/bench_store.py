"""Raw frame reads from the store (rgb + depth + scan, no view work), HDF5 and zarr, 228x304;
and an HDF5 copy with ``--codec gzip`` (read through HDF5's own deflate filter), for comparison.

Run ``pytest packages/msdpn-data/benchmarks/bench_store.py --benchmark-enable``; frames/s is
``FRAMES / mean`` (also in ``extra_info``). The views' target is >= 500 samples/s per core
including ref-d, so this must be well above that.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from msdpn_data.store import StoreWriter, copy_store, open_store
from msdpn_data.testing.stores import rig, wall_scan

FRAMES = 64
SIZE = (228, 304)


def camera_like_frames(n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Images that compress like camera images: smooth shading plus sensor noise; dense depth."""
    rng = np.random.default_rng(0)
    v, u = np.mgrid[0 : SIZE[0], 0 : SIZE[1]].astype(np.float32)
    out = []
    for k in range(n):
        shade = 128 + 60 * np.sin(u / 23 + k) * np.cos(v / 17 - k)
        rgb = np.stack([shade, shade * 0.8 + 20, 255 - shade], -1) + rng.normal(0, 4, (*SIZE, 3))
        depth = 2.0 + v / 100 + 0.5 * np.sin(u / 40 + k) + rng.normal(0, 0.005, SIZE)
        out.append((np.clip(rgb, 0, 255).astype(np.uint8), depth.astype(np.float32)))
    return out


@pytest.fixture(scope="module", params=["h5", "zarr", "h5-gzip"])
def store_path(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    suffix, _, codec = request.param.partition("-")
    path = tmp_path_factory.mktemp("bench") / f"bench.{suffix}"
    camera, t = rig(SIZE)
    with StoreWriter.open(path, dataset="bench", depth_units="mm", depth_range=(0.1, 10.0),
                          command="bench", options={}) as w:
        w.add_sequence("s", camera=camera, laser_to_camera=t, provenance={})
        for k, (rgb, depth) in enumerate(camera_like_frames(FRAMES)):
            w.add_frame("s", key=str(k), rgb=rgb, depth=depth, scan=wall_scan(3.0, 720),
                        timestamp=float(k), split="train")
    if codec:
        return copy_store(path, path.with_name(f"bench-{codec}.{suffix}"), codec=codec)
    return path


def test_raw_frame_reads(benchmark, store_path: Path) -> None:  # noqa: ANN001 - pytest-benchmark fixture
    store = open_store(store_path)
    order = np.random.default_rng(1).permutation(FRAMES)  # shuffled, as a training loader reads

    def read_all() -> int:
        n = 0
        for i in order:
            d = store.read(int(i), ("rgb", "depth", "scan"))
            n += d["rgb"].shape[0] + d["depth"].shape[0] + len(d["scan"])
        return n

    assert benchmark(read_all) == FRAMES * (SIZE[0] * 2 + 720)
    if benchmark.stats is not None:
        benchmark.extra_info["frames_per_s"] = FRAMES / benchmark.stats.stats.mean
        benchmark.extra_info["backend"] = store.backend
        benchmark.extra_info["store"] = store_path.name
