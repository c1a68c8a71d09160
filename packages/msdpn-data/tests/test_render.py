"""FrameRenderer: one rig's frames rendered with no store, exactly as a DepthView renders them."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from msdpn_core.calibration import read_rig
from msdpn_data.augment import jitter_colour
from msdpn_data.render import (
    DropoutConfig,
    FrameRenderer,
    RenderSpec,
    ViewError,
    centre_crop,
    kitti_dc_crop,
)
from msdpn_data.store import open_store
from msdpn_data.testing.stores import make_store, rig, wall_scan
from msdpn_data.views import AugmentConfig, DepthView

SETTINGS = {"size": (24, 32), "crop": (2, 4, 40, 56), "dropout": DropoutConfig(keep_ratio=0.6, seed=3),
            "seed": 5}


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_store(tmp_path_factory.mktemp("render") / "s.h5", frames=6, sequences=2, size=(48, 64))


@pytest.mark.parametrize("method", ["rgb", "proj-d", "ref-d"])
@pytest.mark.parametrize("augment", [None, AugmentConfig()])
def test_a_renderer_on_arrays_equals_the_view_on_the_store(store: Path, method: str,
                                                           augment: AugmentConfig | None) -> None:
    view = DepthView(store, "train", input_method=method, augment=augment, **SETTINGS)
    view.set_epoch(2)
    s = open_store(store)
    for i in range(len(view)):
        frame = s[int(view.frame_indices[i])]
        info = s.sequences[frame.sequence]
        renderer = FrameRenderer(info.camera, info.laser_to_camera, info.gravity, input_method=method,
                                 augment=augment, **SETTINGS)
        got = renderer.render(frame.rgb, frame.depth, frame.scan, index=frame.index, epoch=2)
        want = view[i]
        assert set(got) == set(want)
        for key, value in want.items():
            if isinstance(value, torch.Tensor):
                assert torch.equal(got[key], value), (i, key)
        assert renderer.sample_geometry(frame.index, 2).camera == view.sample_geometry(frame.index, frame.sequence).camera
    s.close()


def test_one_spec_renders_every_sequence_as_the_keywords_do(store: Path) -> None:
    spec = RenderSpec(input_method="proj-d", size=[24, 32], crop=[2, 4, 40, 56], dropout=SETTINGS["dropout"], seed=5)
    same = RenderSpec(input_method="proj-d", **SETTINGS)
    assert (spec.size, spec.crop) == ((24, 32), (2, 4, 40, 56))  # tuples: compared and hashed by value
    assert spec == same and hash(spec) == hash(same)
    view = DepthView(store, "train", spec=spec)
    names = list(open_store(store).sequences)
    assert len(names) == 2 and view.spec is spec and all(view.renderer(n).spec is spec for n in names)
    by_keywords = DepthView(store, "train", input_method="proj-d", **SETTINGS)
    assert by_keywords.spec == spec
    for i in range(len(view)):
        got, want = view[i], by_keywords[i]
        assert all(torch.equal(got[k], v) for k, v in want.items() if isinstance(v, torch.Tensor)), i


@pytest.mark.parametrize(
    "fields,message",
    [
        ({"input_method": "lidar"}, "unknown input method 'lidar'"),
        ({"size": 24}, "size must be (height, width) or None"),
        ({"size": (24, 0)}, "size must be two positive whole pixel counts"),
        ({"crop": "nyu"}, "unknown crop preset 'nyu'"),
        ({"crop": (0, 0, 2.5, 4)}, "crop must be whole pixels with positive size"),
        ({"crop": 3}, "crop must be (top, left, height, width), 'kitti', 'kitti-dc', 'centre' or None"),
        ({"seed": -1}, "seed must be a non-negative integer"),
        ({"dropout": 0.5}, "dropout must be a DropoutConfig, got float"),
        ({"augment": True}, "augment must be an AugmentConfig or None, got bool"),
        ({"input_method": "ref-d", "lines": 4}, "which ref-d (one scan line extruded along gravity) cannot take"),
        ({"input_method": "proj-d", "lines": 0}, "lines must be a positive whole number, got 0"),
        ({"input_method": "proj-d", "line_protocol": "ognidc"}, "line_protocol 'ognidc' needs lines"),
        ({"input_method": "proj-d", "lines": 4, "line_protocol": "every"}, "unknown line protocol 'every'"),
        ({"input_method": "proj-d", "lines": 4, "dropout": DropoutConfig(keep_ratio=0.5)}, "which scan dropout thins"),
    ],
)
def test_a_bad_spec_is_refused_when_it_is_made(fields: dict, message: str) -> None:
    with pytest.raises(ViewError, match=re.escape(message)):
        RenderSpec(**fields)
    camera, laser_to_camera = rig((48, 64))
    with pytest.raises(ViewError) as err:  # given as keywords, the error names where
        FrameRenderer(camera, laser_to_camera, where="rig.yaml", **fields)
    assert str(err.value).startswith("rig.yaml: ") and message in str(err.value)


def test_the_kitti_dc_crop_gives_a_full_frame_and_a_cropped_one_the_same_pixels() -> None:
    assert kitti_dc_crop(375, 1242) == (23, 13, 352, 1216) and kitti_dc_crop(370, 1224) == (18, 4, 352, 1216)
    assert kitti_dc_crop(352, 1216) == (0, 0, 352, 1216) and kitti_dc_crop(300, 1216) is None
    camera, laser_to_camera = rig((352, 1216))
    assert FrameRenderer(camera, laser_to_camera, crop="kitti-dc", size=None).camera == camera
    small, _ = rig((48, 64))
    with pytest.raises(ViewError, match=re.escape("rig.yaml: crop 'kitti-dc' (352x1216, HxW) does not fit the 48x64")):
        FrameRenderer(small, laser_to_camera, crop="kitti-dc", where="rig.yaml")
    with pytest.raises(ViewError, match="rig.yaml: sequence 'a' has no multi-line LiDAR"):
        FrameRenderer(small, laser_to_camera, input_method="proj-d", lines=4, where="rig.yaml", name="a")


def test_a_spec_or_its_fields_not_both(store: Path) -> None:
    with pytest.raises(ViewError, match=re.escape(f"{store}: give a spec or its fields (size), not both")):
        DepthView(store, spec=RenderSpec(), size=(24, 32))
    camera, laser_to_camera = rig((48, 64))
    with pytest.raises(ViewError, match="rig.yaml: spec must be a RenderSpec, got dict"):
        FrameRenderer(camera, laser_to_camera, spec={"size": (24, 32)}, where="rig.yaml")  # type: ignore[arg-type]


def test_rgb_is_the_images_levels_and_jitter_rounds_back_to_them(store: Path) -> None:
    # uint8 0-255; jittered colour is round(255 x the float jitter of the levels / 255)
    s = open_store(store)
    frame, info = s[0], s.sequences[s[0].sequence]
    jitter = AugmentConfig(scale=(1.0, 1.0), rotation_deg=0.0, flip_probability=0.0)
    plain, jittered = (FrameRenderer(info.camera, info.laser_to_camera, info.gravity, augment=a, **SETTINGS)
                       for a in (None, jitter))
    levels = plain.render(frame.rgb, frame.depth, frame.scan, index=frame.index)["rgb"]
    got = jittered.render(frame.rgb, frame.depth, frame.scan, index=frame.index)["rgb"]
    assert levels.dtype == got.dtype == torch.uint8 and got.shape == (3, 24, 32)
    aug = jittered.augmentation(frame.index)
    assert aug.jitters_colour and not aug.moves_geometry
    f = levels.numpy().transpose(1, 2, 0).astype(np.float32) * np.float32(1 / 255)
    want = np.rint(jitter_colour(f, aug) * np.float32(255)).astype(np.uint8).transpose(2, 0, 1)
    np.testing.assert_array_equal(got.numpy(), want)
    assert not torch.equal(got, levels)
    s.close()


def test_depth_in_millimetres_or_metres_renders_the_same(store: Path) -> None:
    s = open_store(store)
    frame, info = s[0], s.sequences[s[0].sequence]
    raw = s.read(0, ("depth_mm",))["depth_mm"]
    renderer = FrameRenderer(info.camera, info.laser_to_camera, info.gravity, **SETTINGS)
    assert np.issubdtype(raw.dtype, np.integer)
    assert torch.equal(renderer.render(frame.rgb, raw, frame.scan)["gt"],
                       renderer.render(frame.rgb, frame.depth, frame.scan)["gt"])
    s.close()


def test_a_rig_file_is_enough(tmp_path: Path) -> None:
    from msdpn_core.calibration import LaserSpec, Rig, write_rig

    camera, laser_to_camera = rig((48, 64))
    scan = wall_scan(3.0)
    spec = LaserSpec(beams=len(scan), angle_min=scan.angle_min, angle_increment=scan.angle_increment,
                     range_min=scan.range_min, range_max=scan.range_max)
    path = tmp_path / "rig.yaml"
    write_rig(path, Rig(camera, laser_to_camera, spec))
    loaded = read_rig(path)
    renderer = FrameRenderer(loaded.camera, loaded.laser_to_camera, loaded.gravity, input_method="proj-d",
                             size=None, where=path)
    sample = renderer.render(np.zeros((48, 64, 3), np.uint8), np.zeros((48, 64), np.float32), scan)
    hits = sample["proj_d"][0]
    assert hits.shape == (48, 64) and torch.allclose(hits[hits > 0], torch.tensor(3.0), atol=1e-4)
    with pytest.raises(ViewError, match="rig.yaml: crop .* lies outside the 48x64 \\(HxW\\) images"):
        FrameRenderer(loaded.camera, loaded.laser_to_camera, crop=(0, 0, 49, 64), where=path)
    with pytest.raises(ViewError, match="rig.yaml: unknown input method 'lidar'"):
        FrameRenderer(loaded.camera, loaded.laser_to_camera, input_method="lidar", where=path)  # type: ignore[arg-type]


def test_centre_crop_keeps_the_output_aspect() -> None:
    # NCLT's upright 1232x1616 image to a 304x228 (H x W) sample: 10 pixels off each side
    assert centre_crop(1616, 1232, (304, 228)) == (0, 10, 1616, 1212)
    # a landscape image to a landscape sample of another aspect: rows off top and bottom
    assert centre_crop(480, 640, (228, 912)) == (160, 0, 160, 640)
    assert centre_crop(48, 64, None) is None
    camera, laser_to_camera = rig((64, 48))
    renderer = FrameRenderer(camera, laser_to_camera, crop="centre", size=(32, 24))
    assert renderer.camera.size == (32, 24)
    assert abs(renderer.camera.fx / renderer.camera.fy - camera.fx / camera.fy) < 1e-9  # no squash


def test_the_renderer_loads_no_store() -> None:
    # in a fresh interpreter: this one has long imported the store and both backends
    loaded = subprocess.run(
        [sys.executable, "-c", "import sys, msdpn_data.render; "
         "print(sorted(m for m in ('h5py', 'zarr', 'msdpn_data.store') if m in sys.modules))"],
        capture_output=True, text=True, check=True,
    )
    assert loaded.stdout.strip() == "[]"
