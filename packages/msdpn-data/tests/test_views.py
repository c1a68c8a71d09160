"""DepthView against real HDF5 and zarr stores: geometry, augmentation, dropout, loading, errors.

Expected values are computed here independently: the intrinsics after crop, resize, zoom, rotation
and mirror by hand from their formulas, the projections with plain numpy.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from msdpn_core.camera import PinholeCamera
from msdpn_core.dropout import random_beam_dropout
from msdpn_core.errors import MsdpnError
from msdpn_core.reference import reference_depth
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform, rotation_from_rpy
from msdpn_data.store import StoreWriter, open_store
from msdpn_data.testing.stores import make_store
from msdpn_data.views import AugmentConfig, DepthView, DropoutConfig, ViewError, kitti_crop
from torch.utils.data import DataLoader, DistributedSampler

H0, W0 = 120, 160
#: Laser axes (x forward, y left, z up) in camera axes (x right, y down, z forward).
LASER_AXES = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
NO_COLOUR = {"brightness": 0.0, "contrast": 0.0, "saturation": 0.0}


def rig(tilted: bool) -> tuple[PinholeCamera, RigidTransform, tuple[float, float, float]]:
    """Sequence A: a level laser 6 cm below the camera. B: skewed K, the laser pitched 4 deg."""
    if not tilted:
        cam = PinholeCamera(fx=110.0, fy=108.0, cx=80.3, cy=58.9, width=W0, height=H0)
        return cam, RigidTransform(LASER_AXES, [0.01, 0.06, 0.02]), (0.0, 0.0, -1.0)
    cam = PinholeCamera(fx=105.0, fy=112.0, cx=78.6, cy=61.2, skew=0.7, width=W0, height=H0)
    pitch = np.deg2rad(4.0)
    r = LASER_AXES @ rotation_from_rpy(0.0, pitch, 0.02)
    return cam, RigidTransform(r, [-0.02, 0.05, 0.0]), (np.sin(pitch), 0.0, -np.cos(pitch))


def scan_of(k: int, seq: int) -> LaserScan:
    """A room-like scan with every kind of no-return and a few range jumps."""
    rng = np.random.default_rng(100 * seq + k)
    n = 361
    a = np.deg2rad(np.linspace(-90, 90, n))
    r = 2.5 + 0.8 * np.sin(3 * a + 0.3 * k) + rng.normal(0, 0.01, n)
    r[rng.choice(n, 12, replace=False)] = 0.0
    r[rng.choice(n, 6, replace=False)] = np.nan
    r[rng.choice(n, 6, replace=False)] = np.inf
    r[150:160] += 1.5  # a jump beyond max_gap at both ends
    return LaserScan(r.astype(np.float32), float(a[0]), float(a[1] - a[0]), 0.1, 30.0)


def content(k: int, seq: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1000 + 100 * seq + k)
    rgb = rng.integers(0, 256, (H0, W0, 3), dtype=np.uint8)
    depth = np.round(rng.uniform(0.5, 12.0, (H0, W0)), 3).astype(np.float32)
    depth[rng.random((H0, W0)) < 0.3] = 0.0
    return rgb, depth


def write_store(path: Path) -> Path:
    """Two sequences: A has 6 train + 2 test frames, B has 4 train + 2 test frames."""
    with StoreWriter.open(path, dataset="views-test", depth_units="m", depth_range=(0.1, 20.0),
                          command="pytest", options={}) as w:
        for s, (name, n_train, n_test) in enumerate((("A", 6, 2), ("B", 4, 2))):
            cam, t, g = rig(tilted=s == 1)
            w.add_sequence(name, camera=cam, laser_to_camera=t, gravity=g, provenance={"test": True})
            for k in range(n_train + n_test):
                rgb, depth = content(k, s)
                w.add_frame(name, key=f"{k:04d}", rgb=rgb, depth=depth, scan=scan_of(k, s),
                            timestamp=10.0 * s + 0.1 * k, split="train" if k < n_train else "test")
    return path


@pytest.fixture(scope="module")
def h5(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_store(tmp_path_factory.mktemp("views") / "rig.h5")


@pytest.fixture(scope="module")
def zarr_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_store(tmp_path_factory.mktemp("views") / "rig.zarr")


# ---------------------------------------------------------------- independent geometry

def intrinsics(cam: PinholeCamera, crop: tuple[int, int, int, int] | None, size: tuple[int, int]) -> dict:
    """Crop then resize, from the pixel-centre formulas: u' = (u - left + 0.5) s - 0.5."""
    top, left, ch, cw = crop or (0, 0, cam.height, cam.width)
    sy, sx = size[0] / ch, size[1] / cw
    return {"fx": cam.fx * sx, "fy": cam.fy * sy, "skew": cam.skew * sx,
            "cx": (cam.cx - left + 0.5) * sx - 0.5, "cy": (cam.cy - top + 0.5) * sy - 0.5,
            "H": size[0], "W": size[1]}


def project(k: dict, points_camera: np.ndarray) -> np.ndarray:
    """z-buffered sparse depth image of camera-frame points, plain numpy."""
    img = np.zeros((k["H"], k["W"]), np.float32)
    p = points_camera[points_camera[:, 2] > 1e-6]
    x, y, z = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], p[:, 2]
    u = np.rint(k["fx"] * x + k["skew"] * y + k["cx"]).astype(int)
    v = np.rint(k["fy"] * y + k["cy"]).astype(int)
    ok = (u >= 0) & (u < k["W"]) & (v >= 0) & (v < k["H"])
    u, v, z = u[ok], v[ok], z[ok]
    order = np.argsort(-z)  # nearest written last wins
    img[v[order], u[order]] = z[order]
    return img


def camera_points(scan: LaserScan, t: RigidTransform) -> np.ndarray:
    r = scan.ranges.astype(np.float64)
    a = scan.angle_min + np.arange(r.size) * scan.angle_increment
    ok = np.isfinite(r) & (r > 0) & (r >= scan.range_min) & (r < scan.range_max)
    pl = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(r)], 1)[ok]
    return pl @ t.rotation.T + t.translation


def nearest_source(back: np.ndarray, size: tuple[int, int], depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Source depth at round(back @ (u, v, 1)) for every output pixel, and where that is unambiguous."""
    vv, uu = np.mgrid[0 : size[0], 0 : size[1]]
    su = back[0, 0] * uu + back[0, 1] * vv + back[0, 2]
    sv = back[1, 0] * uu + back[1, 1] * vv + back[1, 2]
    iu, iv = np.floor(su + 0.5).astype(int), np.floor(sv + 0.5).astype(int)
    inside = (iu >= 0) & (iu < depth.shape[1]) & (iv >= 0) & (iv < depth.shape[0])
    clear = (np.abs(su - np.floor(su) - 0.5) > 1e-4) & (np.abs(sv - np.floor(sv) - 0.5) > 1e-4)
    out = np.zeros(size, np.float32)
    out[inside] = depth[iv[inside], iu[inside]]
    return out, clear


def k_matrix(k: dict) -> np.ndarray:
    return np.array([[k["fx"], k["skew"], k["cx"]], [0, k["fy"], k["cy"]], [0, 0, 1.0]])


# ---------------------------------------------------------------- the sample contract

@pytest.mark.parametrize("method", ["rgb", "proj-d", "ref-d"])
def test_sample_contract(h5: Path, method: str) -> None:
    view = DepthView(h5, split="train", input_method=method, size=(48, 64))
    assert len(view) == 10
    s = view[3]
    assert s["rgb"].shape == (3, 48, 64) and s["rgb"].dtype == torch.uint8  # 0-255: the image's levels
    assert s["rgb"].is_contiguous()
    for name in ("depth", "proj_d", "gt"):
        assert s[name].shape == (1, 48, 64) and s[name].dtype == torch.float32
    assert s["mask"].dtype == torch.bool and torch.equal(s["mask"], s["gt"] > 0)
    assert s["meta"] == {"index": 3, "sequence": "A", "key": "0003", "split": "train",
                         "timestamp": pytest.approx(0.3)}
    assert (s["proj_d"] > 0).sum() > 20
    if method == "rgb":
        assert not s["depth"].any() and "ref_d" not in s
    elif method == "proj-d":
        assert torch.equal(s["depth"], s["proj_d"]) and "ref_d" not in s
    else:
        assert torch.equal(s["depth"], s["ref_d"]) and (s["ref_d"] > 0).float().mean() > 0.3


@pytest.mark.parametrize("crop,size", [(None, (48, 64)), ((10, 20, 100, 120), (50, 60)),
                                       ((5, 7, 90, 140), None), (None, (150, 200))])
def test_proj_d_is_the_scan_projected_into_the_final_intrinsics(h5: Path, crop, size) -> None:
    view = DepthView(h5, split="train", input_method="proj-d", size=size, crop=crop)
    store = open_store(h5)
    out = size or (crop[2], crop[3])
    for i in (0, 7):  # one frame of each sequence
        frame = store[int(view.frame_indices[i])]
        k = intrinsics(frame.camera, crop, out)
        expected = project(k, camera_points(frame.scan, frame.laser_to_camera))
        got = view[i]["proj_d"][0].numpy()
        assert (expected > 0).sum() > 20
        np.testing.assert_allclose(got, expected, rtol=1e-6)


def test_ground_truth_is_nearest_neighbour(h5: Path) -> None:
    view = DepthView(h5, split="train", size=(48, 64), crop=(0, 0, 120, 160))  # factor 2.5
    store = open_store(h5)
    frame = store[0]
    k = intrinsics(frame.camera, None, (48, 64))
    back = (frame.camera.K @ np.linalg.inv(k_matrix(k)))[:2]
    expected, clear = nearest_source(back, (48, 64), frame.depth)
    got = view[0]["gt"][0].numpy()
    assert clear.mean() > 0.9
    np.testing.assert_array_equal(got[clear], expected[clear])
    assert set(np.unique(got)) <= set(np.unique(frame.depth))  # never an interpolated depth


def test_ref_d_is_reference_depth_in_the_final_geometry(h5: Path) -> None:
    view = DepthView(h5, split="train", input_method="ref-d", size=(60, 80), crop=(10, 0, 100, 160),
                     ref_max_gap=0.25)
    store = open_store(h5)
    for i in (1, 8):
        frame = store[int(view.frame_indices[i])]
        cam = frame.camera.crop(0, 10, 160, 100).resize(80, 60)
        expected = reference_depth(frame.scan, cam, frame.laser_to_camera, gravity=frame.gravity, max_gap=0.25)
        np.testing.assert_array_equal(view[i]["ref_d"][0].numpy(), expected)


@pytest.mark.parametrize("bridge", [True, False])
def test_ref_d_under_dropout_joins_across_the_dropped_beams(h5: Path, bridge: bool) -> None:
    """By default ref-d joins the beams that remain, as a sparser sensor's (the dropped beams
    bridged); ``bridge=False`` breaks the polyline at every dropped beam."""
    dropout = DropoutConfig(keep_ratio=0.5, seed=7, bridge=bridge)
    view = DepthView(h5, split="train", input_method="ref-d", size=(60, 80), dropout=dropout)
    full = DepthView(h5, split="train", input_method="ref-d", size=(60, 80))
    store = open_store(h5)
    for i in (1, 8):
        index = int(view.frame_indices[i])
        frame = store[index]
        kept = random_beam_dropout(frame.scan, 0.5, (7, index))
        removed = frame.scan.valid & ~kept.valid
        cam = frame.camera.resize(80, 60)
        expected = reference_depth(kept, cam, frame.laser_to_camera, gravity=frame.gravity,
                                   bridge=removed if bridge else None)
        got = view[i]["ref_d"][0].numpy()
        np.testing.assert_array_equal(got, expected)
        cover, full_cover = (got > 0).mean(), (full[i]["ref_d"] > 0).float().mean().item()
        if bridge:  # half the beams still cover most of what the whole scan covers
            assert cover > 0.75 * full_cover
        else:  # only about a quarter of the segments survive
            assert cover < 0.5 * full_cover


def test_wall_store_agrees_everywhere(tmp_path: Path) -> None:
    """make_store's wall: proj-d hits, ref-d and the ground truth all equal the wall depth."""
    path = make_store(tmp_path / "wall.zarr", frames=4, size=(48, 64))
    view = DepthView(path, split="train", size=(24, 32))
    for i in range(len(view)):
        s = view[i]
        wall = s["gt"][0, 0, 0].item()
        assert torch.all(s["gt"] == wall)
        hits = s["proj_d"] > 0
        assert hits.sum() >= 30
        torch.testing.assert_close(s["proj_d"][hits], torch.full((int(hits.sum()),), wall), rtol=1e-5, atol=0)
        torch.testing.assert_close(s["ref_d"], torch.full_like(s["ref_d"], wall), rtol=1e-5, atol=0)


def test_deep_stores_with_uint32_millimetres(tmp_path: Path) -> None:
    """A depth range beyond 65.535 m stores uint32 millimetres (KITTI's 80 m)."""
    path = make_store(tmp_path / "deep.h5", frames=2, size=(48, 64), wall=70.0, depth_range=(0.1, 80.0))
    assert open_store(path).read(0, ("depth_mm",))["depth_mm"].dtype == np.uint32
    s = DepthView(path, split="train", size=(24, 32), augment=AugmentConfig(**NO_COLOUR))[0]
    assert torch.all(s["gt"][s["mask"]] == 70.0) and s["mask"].float().mean() > 0.5


def test_hdf5_and_zarr_give_identical_samples(h5: Path, zarr_store: Path) -> None:
    kw = {"split": "train", "size": (48, 64), "dropout": DropoutConfig(keep_ratio=0.6, seed=3),
          "augment": AugmentConfig(), "seed": 11}
    a, b = DepthView(h5, **kw), DepthView(zarr_store, **kw)
    for i in range(len(a)):
        sa, sb = a[i], b[i]
        for name in ("rgb", "depth", "proj_d", "ref_d", "gt", "mask"):
            assert torch.equal(sa[name], sb[name]), name
        assert sa["meta"] == sb["meta"]


# ---------------------------------------------------------------- augmentation geometry

def aug_view(h5: Path, method: str = "ref-d", **aug) -> DepthView:
    cfg = AugmentConfig(**({"scale": (1.0, 1.0), "rotation_deg": 0.0, "flip_probability": 0.0} | NO_COLOUR | aug))
    return DepthView(h5, split="train", input_method=method, size=(48, 64), crop=(0, 0, 120, 160), augment=cfg)


def test_flip_mirrors_every_output(h5: Path) -> None:
    plain = DepthView(h5, split="train", size=(48, 64), crop=(0, 0, 120, 160))
    flipped = aug_view(h5, flip_probability=1.0)
    for i in (0, 2, 6, 9):  # both sequences; B has skew and a pitched laser
        a, b = plain[i], flipped[i]
        assert flipped.augmentation(int(flipped.frame_indices[i])).flip
        torch.testing.assert_close(b["proj_d"], a["proj_d"].flip(-1), rtol=1e-5, atol=0)
        assert torch.equal(b["gt"], a["gt"].flip(-1))  # factor 2.5: no rounding ties
        assert (b["rgb"].int() - a["rgb"].flip(-1).int()).abs().max() <= 1  # one grey level
        close = torch.isclose(b["ref_d"], a["ref_d"].flip(-1), rtol=1e-4, atol=0)
        assert close.float().mean() > 0.995  # strip edges may round either way
        assert (a["ref_d"] > 0).float().mean() > 0.3


@pytest.mark.parametrize("i", [1, 8])
def test_rotation_turns_the_camera_about_its_optical_axis(h5: Path, i: int) -> None:
    view = aug_view(h5, rotation_deg=8.0)
    store = open_store(h5)
    index = int(view.frame_indices[i])
    frame = store[index]
    angle = view.augmentation(index).angle
    assert abs(angle) > np.deg2rad(0.5)
    c, s = np.cos(angle), np.sin(angle)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    k = intrinsics(frame.camera, None, (48, 64))
    sample = view[i]
    expected = project(k, camera_points(frame.scan, frame.laser_to_camera) @ rz.T)
    np.testing.assert_allclose(sample["proj_d"][0].numpy(), expected, rtol=1e-6)
    # Ground truth: output pixel -> rotate the ray back -> source pixel, nearest.
    back = (frame.camera.K @ rz.T @ np.linalg.inv(k_matrix(k)))[:2]
    gt, clear = nearest_source(back, (48, 64), frame.depth)
    np.testing.assert_array_equal(sample["gt"][0].numpy()[clear], gt[clear])
    # ref-d: the core's reference depth for the rotated extrinsics.
    geo = view.sample_geometry(index, frame.sequence)
    np.testing.assert_allclose(geo.laser_to_camera.rotation, rz @ frame.laser_to_camera.rotation, atol=1e-12)
    ref = reference_depth(frame.scan, geo.camera, geo.laser_to_camera, gravity=frame.gravity, max_gap=0.3)
    np.testing.assert_array_equal(sample["ref_d"][0].numpy(), ref)


@pytest.mark.parametrize("divide", [False, True])
def test_scale_zooms_about_the_centre(h5: Path, divide: bool) -> None:
    view = aug_view(h5, scale=(1.2, 1.6), divide_depth_by_scale=divide)
    store = open_store(h5)
    frame = store[2]
    s = view.augmentation(2).scale
    assert 1.2 <= s <= 1.6
    k = intrinsics(frame.camera, None, (48, 64))
    cu, cv = (64 - 1) / 2, (48 - 1) / 2
    k |= {"fx": k["fx"] * s, "fy": k["fy"] * s, "skew": k["skew"] * s,
          "cx": s * (k["cx"] - cu) + cu, "cy": s * (k["cy"] - cv) + cv}
    factor = 1 / s if divide else 1.0
    sample = view[2]
    expected = project(k, camera_points(frame.scan, frame.laser_to_camera)) * np.float32(factor)
    np.testing.assert_allclose(sample["proj_d"][0].numpy(), expected, rtol=1e-6)
    back = (frame.camera.K @ np.linalg.inv(k_matrix(k)))[:2]
    gt, clear = nearest_source(back, (48, 64), frame.depth)
    np.testing.assert_allclose(sample["gt"][0].numpy()[clear], gt[clear] * np.float32(factor), rtol=1e-6)


def test_colour_jitter_changes_only_the_image(h5: Path) -> None:
    plain = aug_view(h5)
    jitter = aug_view(h5, brightness=0.4, contrast=0.4, saturation=0.4)
    a, b = plain[4], jitter[4]
    assert not torch.equal(a["rgb"], b["rgb"])
    for name in ("proj_d", "ref_d", "gt", "mask"):
        assert torch.equal(a[name], b[name])


# ---------------------------------------------------------------- determinism and dropout

def test_augmentation_is_reproducible_per_seed_and_epoch(h5: Path) -> None:
    kw = {"split": "train", "size": (48, 64), "augment": AugmentConfig(), "seed": 5}
    a, b = DepthView(h5, **kw), DepthView(h5, **kw)
    assert all(torch.equal(a[i]["rgb"], b[i]["rgb"]) for i in range(len(a)))
    before = [a.augmentation(i) for i in range(len(a))]
    a.set_epoch(1)
    after = [a.augmentation(i) for i in range(len(a))]
    assert before != after
    a.set_epoch(0)
    assert [a.augmentation(i) for i in range(len(a))] == before
    other = DepthView(h5, **(kw | {"seed": 6}))
    assert [other.augmentation(i) for i in range(len(a))] != before


def test_evaluation_views_ignore_the_epoch(h5: Path) -> None:
    view = DepthView(h5, split="test", size=(48, 64), dropout=DropoutConfig(keep_ratio=0.5, seed=2))
    first = [view[i] for i in range(len(view))]
    view.set_epoch(7)
    for i, s in enumerate(first):
        again = view[i]
        assert all(torch.equal(s[k], again[k]) for k in ("rgb", "proj_d", "ref_d", "gt"))


def test_dropout_keeps_the_ratio_and_is_fixed_per_frame(h5: Path) -> None:
    store = open_store(h5)
    cfg = DropoutConfig(mode="random", keep_ratio=0.4, seed=9)
    view = DepthView(h5, split="train", input_method="proj-d", size=(48, 64), dropout=cfg)
    for i in (0, 5, 8):
        index = int(view.frame_indices[i])
        frame = store[index]
        kept = cfg.apply(frame.scan, index)
        assert int(kept.valid.sum()) == round(0.4 * int(frame.scan.valid.sum()))
        assert np.all(frame.scan.valid[kept.valid])  # only valid beams survive
        k = intrinsics(frame.camera, None, (48, 64))
        expected = project(k, camera_points(kept, frame.laser_to_camera))
        np.testing.assert_allclose(view[i]["proj_d"][0].numpy(), expected, rtol=1e-6)
    scan = store[0].scan
    masks = [cfg.apply(scan, i).valid for i in (0, 1)]
    assert not np.array_equal(masks[0], masks[1])  # frames differ ...
    assert np.array_equal(cfg.apply(scan, 0).valid, masks[0])  # ... each is fixed
    other = DropoutConfig(keep_ratio=0.4, seed=10).apply(scan, 0).valid
    assert not np.array_equal(other, masks[0])


def test_decimation(h5: Path) -> None:
    store = open_store(h5)
    scan = store[0].scan
    cfg = DropoutConfig(mode="decimate", target_increment=4 * scan.angle_increment)
    out = cfg.apply(scan, 0)
    assert len(out) == -(-len(scan) // 4) and out.angle_increment == pytest.approx(4 * scan.angle_increment)
    both = DropoutConfig(mode="decimate", target_increment=4 * scan.angle_increment, keep_ratio=0.5).apply(scan, 0)
    assert int(both.valid.sum()) == round(0.5 * int(out.valid.sum()))
    view = DepthView(h5, split="train", input_method="proj-d", size=(48, 64), dropout=cfg)
    full = DepthView(h5, split="train", input_method="proj-d", size=(48, 64))
    assert 0 < (view[0]["proj_d"] > 0).sum() < (full[0]["proj_d"] > 0).sum()


# ---------------------------------------------------------------- loading

def assert_same_batches(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for name in ("rgb", "depth", "proj_d", "ref_d", "gt", "mask"):
            assert torch.equal(x[name], y[name]), name
        assert torch.equal(x["meta"]["index"], y["meta"]["index"])
        assert x["meta"]["key"] == y["meta"]["key"]


@pytest.mark.parametrize("method", ["proj-d", "ref-d"])
@pytest.mark.parametrize("augment", [None, AugmentConfig()])
def test_a_batch_is_its_samples_one_by_one(h5: Path, method: str, augment: AugmentConfig | None) -> None:
    """``__getitems__`` (one batched scan encoding per sample geometry) gives exactly ``view[i]``
    for each index: both sequences, a repeat and a negative index in one batch."""
    view = DepthView(h5, split="train", input_method=method, size=(48, 64), augment=augment, seed=2,
                     dropout=DropoutConfig(keep_ratio=0.6, seed=5))
    indices = [0, 7, 3, 3, -1, 9, 5]
    batch = view.__getitems__(indices)
    assert [s["meta"]["sequence"] for s in batch] == ["A", "B", "A", "A", "B", "B", "A"]
    for i, got in zip(indices, batch, strict=True):
        want = view[i]
        assert got.keys() == want.keys() and got["meta"] == want["meta"]
        for name, value in want.items():
            if isinstance(value, torch.Tensor):
                assert torch.equal(got[name], value), (i, name)
                assert got[name].is_contiguous(), name  # collation needs no transposing copy
    with pytest.raises(IndexError, match="sample 10 out of range"):
        view.__getitems__([1, 10])


def test_a_data_loader_fetches_whole_batches(h5: Path) -> None:
    calls = []

    class Counting(DepthView):
        def __getitems__(self, indices):
            calls.append(list(indices))
            return super().__getitems__(indices)

    view = Counting(h5, split="train", size=(24, 32))
    batches = list(DataLoader(view, batch_size=4))
    assert calls == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9]]
    assert batches[0]["ref_d"].shape == (4, 1, 24, 32)
    assert torch.equal(batches[2]["gt"][1], view[9]["gt"])


def test_workers_give_the_same_samples(zarr_store: Path) -> None:
    view = DepthView(zarr_store, split="train", size=(48, 64), augment=AugmentConfig(), seed=1,
                     dropout=DropoutConfig(keep_ratio=0.7, seed=4))
    view.set_epoch(3)
    serial = list(DataLoader(view, batch_size=3, num_workers=0))
    assert serial[0]["rgb"].shape == (3, 3, 48, 64)
    assert serial[0]["meta"]["sequence"] == ["A", "A", "A"]
    loader = DataLoader(view, batch_size=3, num_workers=2, persistent_workers=True)
    assert_same_batches(serial, list(loader))
    view.set_epoch(4)  # reaches the persistent workers
    assert_same_batches(list(DataLoader(view, batch_size=3, num_workers=0)), list(loader))


def test_distributed_sampler_partitions_the_split(h5: Path) -> None:
    view = DepthView(h5, split="train", size=(24, 32), input_method="proj-d")
    seen = []
    for rank in (0, 1):
        sampler = DistributedSampler(view, num_replicas=2, rank=rank, shuffle=True, seed=0)
        sampler.set_epoch(2)
        batches = DataLoader(view, batch_size=2, sampler=sampler)
        seen.append([int(i) for b in batches for i in b["meta"]["index"]])
    assert len(seen[0]) == len(seen[1]) == 5
    assert not set(seen[0]) & set(seen[1])
    assert sorted(seen[0] + seen[1]) == sorted(view.frame_indices.tolist())


# ---------------------------------------------------------------- presets and errors

def test_kitti_crop_preset(tmp_path: Path) -> None:
    assert kitti_crop(375, 1242) == (136, 154, 228, 912)
    assert kitti_crop(370, 1226) == (136, 154, 228, 912)
    assert kitti_crop(188, 621) == (68, 77, 114, 456)
    path = make_store(tmp_path / "half-kitti.h5", frames=2, size=(188, 621))
    s = DepthView(path, split="train", crop="kitti", size=None)[0]
    assert s["rgb"].shape == (3, 114, 456)
    assert (s["proj_d"] > 0).sum() > 40


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"split": "validation"}, "unknown split 'validation'"),
        ({"split": "val"}, "split 'val' is empty"),
        ({"input_method": "depth"}, "unknown input method 'depth'"),
        ({"crop": (100, 0, 40, 160)}, "outside the 120x160 (HxW) images of sequence 'A'"),
        ({"crop": "nyu"}, "unknown crop preset 'nyu'"),
        ({"size": (0, 10)}, "size must be two positive"),
    ],
)
def test_bad_options_name_the_store(h5: Path, kwargs: dict, message: str) -> None:
    with pytest.raises(ViewError) as err:
        DepthView(h5, **kwargs)
    text = str(err.value)
    assert isinstance(err.value, MsdpnError) and str(h5) in text and message in text
    assert "\n" not in text


def test_an_opened_store_works_and_anything_else_is_refused(h5: Path) -> None:
    store = open_store(h5)
    a, b = DepthView(store, split="test", size=(24, 32)), DepthView(h5, split="test", size=(24, 32))
    assert torch.equal(a[0]["ref_d"], b[0]["ref_d"])
    with pytest.raises(ViewError, match="needs a store path or an opened Store"):
        DepthView(42)


def test_bad_dropout_configs() -> None:
    for kwargs in ({"mode": "ring"}, {"keep_ratio": 1.5}, {"mode": "decimate"}, {"seed": -1}, {"bridge": 1}):
        with pytest.raises(ViewError):
            DropoutConfig(**kwargs)
