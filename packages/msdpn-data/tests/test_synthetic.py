"""The synthetic dataset: physical consistency of laser and depth, determinism, resume, splits,
the scan's image rows, the street family, the optional depth noise, and the ``synth`` command."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_core.projection import project_scan
from msdpn_data.cli import main
from msdpn_data.store import StoreIncompleteError, open_store
from msdpn_data.synthetic import rig as rigmod
from msdpn_data.synthetic.generate import (
    SequenceRenderer,
    SynthConfig,
    declare_sequence,
    frame_key,
    open_writer,
    plan_sequences,
    write_synthetic,
)

SMALL = SynthConfig(frames=10, test_frames=4, width=76, height=57, min_length=3, max_length=6)


def _frames(cfg: SynthConfig, per_sequence: int, sequences: int):  # noqa: ANN202
    for plan in plan_sequences(cfg)[:sequences]:
        r = SequenceRenderer(cfg, plan)
        for i in np.linspace(0, plan.n_frames - 1, per_sequence).astype(int):
            yield r, r.render(int(i))


@pytest.mark.parametrize("noise", [0.0, rigmod.LASER_NOISE])
def test_laser_ray_cast_agrees_with_depth_where_the_scan_projects(noise: float) -> None:
    cfg = SynthConfig(frames=120, test_frames=0, width=160, height=120, laser_noise=noise)
    errors, depths = [], []
    for r, f in _frames(cfg, per_sequence=2, sequences=3):
        hits = project_scan(f.scan, r.rig.camera, r.rig.laser_to_camera)
        assert len(hits) > 50  # the scan crosses the image
        gt = f.depth[hits.v, hits.u]
        ok = gt > 0
        errors.append(hits.depth[ok] - gt[ok])
        depths.append(gt[ok])
    e, z = np.concatenate(errors), np.concatenate(depths)
    # Rounding to the nearest pixel centre costs a little on slanted surfaces (up to ~2 % of the
    # depth) and a lot at depth edges; elsewhere the two casts agree to the laser noise.
    assert np.mean(np.abs(e) < 3 * noise + 0.01 + 0.02 * z) > 0.97
    robust_sigma = 1.4826 * np.median(np.abs(e - np.median(e)))
    assert robust_sigma < noise + 0.006
    if noise:
        assert robust_sigma > 0.6 * noise


def _store_arrays(path: Path) -> list[tuple]:
    store = open_store(path)
    return [(f.sequence, f.key, f.split, f.timestamp, f.rgb.tobytes(), f.depth.tobytes(),
             f.scan.ranges.tobytes(), f.laser_to_camera.matrix.tobytes(), f.camera) for f in store]


def test_same_seed_gives_byte_identical_frames(tmp_path: Path) -> None:
    write_synthetic(SMALL, tmp_path / "a.h5", progress=False)
    write_synthetic(SMALL, tmp_path / "b.h5", progress=False)
    a, b = _store_arrays(tmp_path / "a.h5"), _store_arrays(tmp_path / "b.h5")
    assert len(a) == SMALL.frames + SMALL.test_frames
    assert a == b
    sa, sb = open_store(tmp_path / "a.h5"), open_store(tmp_path / "b.h5")
    for name in sa.sequences:
        np.testing.assert_array_equal(sa.checksums(name), sb.checksums(name))
    import dataclasses

    write_synthetic(dataclasses.replace(SMALL, seed=1), tmp_path / "c.h5", progress=False)
    c = _store_arrays(tmp_path / "c.h5")
    assert [x[4] for x in c] != [x[4] for x in a]


@pytest.mark.slow
def test_worker_processes_give_the_same_frames(tmp_path: Path) -> None:
    write_synthetic(SMALL, tmp_path / "one.h5", progress=False)
    write_synthetic(SMALL, tmp_path / "two.h5", progress=False, workers=2)
    assert _store_arrays(tmp_path / "one.h5") == _store_arrays(tmp_path / "two.h5")


def test_interrupted_generation_resumes_to_the_same_store(tmp_path: Path) -> None:
    fresh, resumed = tmp_path / "fresh.h5", tmp_path / "resumed.h5"
    write_synthetic(SMALL, fresh, progress=False)
    plan = plan_sequences(SMALL)[0]
    # A run interrupted after the first three frames: the writer's block ends by an exception,
    # which commits what was written but leaves the store incomplete.
    with pytest.raises(KeyboardInterrupt), open_writer(SMALL, resumed) as writer:
        r = SequenceRenderer(SMALL, plan)
        declare_sequence(writer, r)
        for i in range(3):
            f = r.render(i)
            writer.add_frame(plan.name, key=f.key, rgb=f.rgb, depth=f.depth, scan=f.scan,
                             timestamp=f.timestamp, split=plan.split)
        raise KeyboardInterrupt
    with pytest.raises(StoreIncompleteError, match="msdpn-data synth --out"):
        open_store(resumed)
    summary = write_synthetic(SMALL, resumed, progress=False)
    assert summary["written"] == SMALL.frames + SMALL.test_frames - 3
    assert _store_arrays(resumed) == _store_arrays(fresh)
    # A complete store is left alone.
    assert write_synthetic(SMALL, resumed, progress=False)["written"] == 0


def test_train_and_test_scenes_are_disjoint(tmp_path: Path) -> None:
    write_synthetic(SMALL, tmp_path / "s.h5", progress=False)
    store = open_store(tmp_path / "s.h5")
    assert len(store.indices("train")) == SMALL.frames
    assert len(store.indices("test")) == SMALL.test_frames
    scenes: dict[str, set] = {"train": set(), "test": set()}
    digests: dict[str, set] = {"train": set(), "test": set()}
    for name, info in store.sequences.items():
        splits = set(store.table.split[store.indices(sequence=name)])
        assert len(splits) == 1
        split = splits.pop()
        scenes[split].add(info.provenance["scene"])
        digests[split].add(info.provenance["scene_digest"])
        np.testing.assert_allclose(info.gravity, [0.0, 0.0, -1.0])
    assert scenes["train"] and scenes["test"]
    assert not scenes["train"] & scenes["test"]
    assert not digests["train"] & digests["test"]
    # More train frames add train scenes; the test split stays the same.
    more = plan_sequences(SynthConfig(frames=SMALL.frames * 3, test_frames=SMALL.test_frames,
                                      min_length=3, max_length=6))
    assert [p for p in more if p.split == "test"] == [p for p in plan_sequences(SMALL) if p.split == "test"]


def test_projected_scan_rows_fall_in_the_papers_band() -> None:
    """Minimum image row of the projected scan at 304x228: the paper reports 101.2 +/- 8.8."""
    cfg = SynthConfig()  # the default dataset's plan, 304x228
    min_v = []
    for plan in plan_sequences(cfg):
        r = SequenceRenderer(cfg, plan)
        assert r.rig.camera == rigmod.NATIVE_CAMERA.resize(304, 228)
        for i in range(0, plan.n_frames, 6):
            hits = project_scan(r.scan(i), r.rig.camera, r.rig.laser_to_camera)
            if len(hits):
                min_v.append(hits.v.min())
    v = np.asarray(min_v, dtype=np.float64)
    assert v.size > 300
    assert 92 <= v.mean() <= 110
    assert 4 <= v.std() <= 14
    assert np.percentile(v, 10) < v.mean() < np.percentile(v, 90)


def test_scan_layout_is_a_ust20lx() -> None:
    cfg = SynthConfig(family="street", frames=20, test_frames=0, width=40, height=30)
    plan = plan_sequences(cfg)[0]
    scan = SequenceRenderer(cfg, plan).scan(0)
    assert len(scan) == 1081
    assert scan.angle_min == pytest.approx(np.deg2rad(-135))
    assert scan.angle_increment == pytest.approx(np.deg2rad(0.25))
    assert scan.range_max == 20.0
    # On a street much is out of range: no return (inf), never a reading >= 20 m.
    assert np.isinf(scan.ranges).any()
    finite = scan.ranges[np.isfinite(scan.ranges)]
    assert finite.size > 100 and finite.max() < 20.0


def test_street_family_has_kitti_like_depths_and_sky() -> None:
    cfg = SynthConfig(family="street", frames=80, test_frames=0, width=96, height=72)
    far, sky = [], []
    for _, f in _frames(cfg, per_sequence=2, sequences=3):
        assert f.depth.max() <= 80.0
        far.append(f.depth.max())
        sky.append(np.mean(f.depth[:10] == 0))
        assert f.rgb.std() > 10
    assert max(far) > 40.0
    assert max(sky) > 0.05


def test_optional_realsense_noise_and_holes() -> None:
    import dataclasses

    clean_cfg = SynthConfig(frames=20, test_frames=0, width=96, height=72)
    noisy_cfg = dataclasses.replace(clean_cfg, depth_noise=True)
    plan = plan_sequences(clean_cfg)[0]
    clean = SequenceRenderer(clean_cfg, plan).render(3)
    noisy = SequenceRenderer(noisy_cfg, plan).render(3)
    np.testing.assert_array_equal(clean.rgb, noisy.rgb)
    both = (clean.depth > 0) & (noisy.depth > 0)
    holes = (clean.depth > 0) & (noisy.depth == 0)
    assert 0.02 < holes.mean() < 0.5
    rel = np.abs(noisy.depth[both] - clean.depth[both]) / clean.depth[both]
    assert 0 < np.median(rel) < 0.03


def test_synth_command_writes_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "cli.h5"
    args = ["synth", "--out", str(out), "--frames", "4", "--test-frames", "2", "--size", "30x40",
            "--min-length", "2", "--max-length", "3", "--no-progress"]
    first = CliRunner().invoke(main, args)
    assert first.exit_code == 0, first.output
    assert "6 frames (6 generated" in first.output
    store = open_store(out)
    assert store.sequences[store.table.sequence[0]].camera.size == (30, 40)
    assert store.attrs_all["command"].startswith(f"msdpn-data synth --out {out} --frames 4 --test-frames 2")
    again = CliRunner().invoke(main, args)
    assert again.exit_code == 0 and "6 already there" in again.output
    other = CliRunner().invoke(main, args[:-1] + ["--seed", "5", "--no-progress"])
    assert other.exit_code == 1 and other.output.startswith("error: ") and "cannot resume" in other.output
    bad = CliRunner().invoke(main, ["synth", "--out", str(tmp_path / "x.h5"), "--size", "40by30"])
    assert bad.exit_code == 2 and "HxW" in bad.output
    assert frame_key(7) == "000007"


def test_synth_size_is_hxw_and_keeps_the_cameras_aspect(tmp_path: Path) -> None:
    """--size is HxW; the old WxH order is read only where it alone keeps the camera's aspect,
    with a deprecation warning; a size that would stretch the images needs --stretch."""
    base = ["synth", "--frames", "2", "--test-frames", "0", "--min-length", "2", "--max-length", "2", "--no-progress"]

    def synth(name: str, *extra: str):  # noqa: ANN202
        res = CliRunner().invoke(main, [*base, "--out", str(tmp_path / name), *extra])
        return res, (open_store(tmp_path / name) if res.exit_code == 0 else None)

    res, store = synth("hw.h5", "--size", "60x80")
    assert res.exit_code == 0 and "warning" not in res.stderr, res.output
    cam = store.sequences[store.table.sequence[0]].camera
    assert cam.size == (60, 80) and cam.fx == pytest.approx(cam.fy, rel=1e-3)  # not fx 57.7 / fy 102.6
    assert "--size 60x80" in store.attrs_all["command"] and "--stretch" not in store.attrs_all["command"]
    res, store = synth("wh.h5", "--size", "80x60")  # the old order: 80 wide, 60 high
    assert res.exit_code == 0, res.output
    assert store.sequences[store.table.sequence[0]].camera.size == (60, 80)
    assert "--size 80x60 read as WxH" in res.stderr and "write --size 60x80" in res.stderr
    res, _ = synth("square.h5", "--size", "80x80")
    assert res.exit_code == 2 and not (tmp_path / "square.h5").exists()
    assert "80x80 (HxW) would stretch the 480x640 synthetic camera's images" in res.output
    assert "such as 60x80" in res.output and "--stretch" in res.output
    res, store = synth("square.h5", "--size", "80x80", "--stretch")
    assert res.exit_code == 0, res.output
    cam = store.sequences[store.table.sequence[0]].camera
    assert cam.size == (80, 80) and cam.fy / cam.fx == pytest.approx(4 / 3, rel=1e-3)
    assert store.attrs_all["command"].endswith("--size 80x80 --stretch")
