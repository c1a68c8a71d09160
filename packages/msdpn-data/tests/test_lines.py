"""N lines of the HDL-64E (``msdpn_core.lines``) on a real KITTI frame, each recipe against an
independent reimplementation written here from its published steps, and the measured table of
docs/datasets/kitti.md.

The frame is the committed real sweep (tests/data/kitti-raw-2011_09_26) projected into camera 2
as the benchmark's velodyne_raw holds it (z-buffered, depth to 1/256 m); each pixel's true ring
comes from the store's conversion (``msdpn-data convert kitti-dc``), checked against rings found
here by walking the sweep's azimuths.
"""

from __future__ import annotations

import functools
import math
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_core.calibration.kitti import read_kitti_raw_calibration
from msdpn_core.camera import PinholeCamera
from msdpn_core.lines import NO_RING, LineProtocolError, keep_lines, ring_choice
from msdpn_core.transform import RigidTransform
from msdpn_data.cli import main
from msdpn_data.converters.velodyne import SliceConfig, find_rings, finite_points
from msdpn_data.converters.velodyne_raw import projected_rings, ring_image
from msdpn_data.store import open_store
from msdpn_data.testing.stores import make_store
from msdpn_data.views import DepthView, DropoutConfig, ViewError
from msdpn_test_helpers import kitti_dc, sweeps

COMMITTED, _ = sweeps.real_samples(__file__)
DOCS = Path(__file__).resolve().parents[3] / "docs" / "datasets" / "kitti.md"
LINES = (1, 4, 16, 64)


@functools.cache
def real_frame() -> tuple[np.ndarray, np.ndarray, PinholeCamera, RigidTransform]:
    """The committed sweep: ``(N, 4)`` points, camera 2, Velodyne -> camera 2, and its
    velodyne_raw-like depth image (metres, quantised to 1/256 m)."""
    calib = read_kitti_raw_calibration(COMMITTED / "calib_cam_to_cam.txt", COMMITTED / "calib_velo_to_cam.txt")
    camera, velo = calib.camera(2, 1242, 375), calib.velo_to_camera(2)
    cloud = sweeps.read_velodyne_gz(COMMITTED / "0000000000.bin.gz")
    depth = np.zeros(camera.size)
    uvz = velo.apply(cloud[:, :3]) @ camera.K.T
    front = uvz[:, 2] > 0
    u = np.rint(uvz[front, 0] / uvz[front, 2]).astype(int)
    v = np.rint(uvz[front, 1] / uvz[front, 2]).astype(int)
    z = uvz[front, 2]
    inside = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    depth[:] = np.inf
    np.minimum.at(depth, (v[inside], u[inside]), z[inside])
    depth[np.isinf(depth)] = 0
    return cloud, np.rint(depth * 256) / 256, camera, velo


@functools.cache
def rings_here() -> np.ndarray:
    """Each pixel's ring, found here: a new laser starts wherever the azimuth (from 0 to 360 deg,
    counter-clockwise from straight ahead) falls back by more than half a turn; then the point
    nearest the camera on each pixel gives the pixel its laser."""
    cloud, depth, camera, velo = real_frame()
    azimuth = np.degrees(np.arctan2(cloud[:, 1], cloud[:, 0])) % 360
    laser, lasers = 0, np.zeros(len(cloud), int)
    for i in range(1, len(cloud)):
        laser += azimuth[i] < azimuth[i - 1] - 180
        lasers[i] = laser
    uvz = velo.apply(cloud[:, :3]) @ camera.K.T
    out = np.full(camera.size, NO_RING, np.uint8)
    best = np.full(camera.size, np.inf)
    for (x, y, z), r in zip(uvz, lasers, strict=True):
        if z <= 0:
            continue
        u, v = round(x / z), round(y / z)
        if 0 <= u < camera.width and 0 <= v < camera.height and z < best[v, u]:
            best[v, u], out[v, u] = z, r
    return out


@functools.cache
def stored_rings() -> np.ndarray:
    """The rings the converter gives the velodyne_raw pixels (projected scan, then matched)."""
    cloud, depth, camera, velo = real_frame()
    pts = finite_points(cloud)
    raw_depth, raw_ring = projected_rings(pts, find_rings(pts, SliceConfig()), camera, velo)
    return ring_image(depth.astype(np.float32), raw_depth, raw_ring)


# --- the peers' published steps, written out here ------------------------------------------------

def camera_pitch(depth_map: np.ndarray, intrinsics: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The first steps of both camera-frame recipes: the pixels with depth back-projected,
    ``K^-1 [u, v, 1] z``, and their pitch ``arcsin(y / |p|)``."""
    v, u = np.nonzero(depth_map)
    z = depth_map[v, u]
    points = (np.linalg.inv(intrinsics) @ (np.vstack([u, v, np.ones_like(u)]) * z)).T
    return v, u, np.arcsin(points[:, 1] / np.linalg.norm(points, 2, axis=1))


def pixels(shape: tuple[int, int], v: np.ndarray, u: np.ndarray) -> np.ndarray:
    mask = np.zeros(shape, bool)
    mask[v, u] = True
    return mask


def ognidc(depth_map: np.ndarray, intrinsics: np.ndarray, keep_ratio: float) -> np.ndarray:
    """OGNI-DC, src/data/kittidc.py: all lines at keep_ratio >= 0.9999, else sample_lidar_lines."""
    if keep_ratio >= 0.9999:
        return depth_map > 0
    v, u, pitch = camera_pitch(depth_map, intrinsics)
    angle_interval = (pitch.max() - pitch.min()) / 64.0
    angle_label = np.round((pitch - pitch.min()) / angle_interval)
    keep = angle_label % (1.0 / keep_ratio) == 0
    return pixels(depth_map.shape, v[keep], u[keep])


def depthprompting(depth_map: np.ndarray, intrinsics: np.ndarray, keep_ratio: float) -> np.ndarray:
    """DepthPrompting, data/lidar.py (its loader keeps all 64 lines as they are)."""
    if keep_ratio >= 0.9999:
        return depth_map > 0
    v, u, pitch = camera_pitch(depth_map, intrinsics)
    angle_interval = (pitch.max() - pitch.min()) / 65.0
    angle_label = np.round((pitch - pitch.min()) / angle_interval) + (1.0 / keep_ratio) / 2.0
    keep = angle_label % (1.0 / keep_ratio) == 0
    return pixels(depth_map.shape, v[keep], u[keep])


def pitch_bins(depth_map: np.ndarray, intrinsic: np.ndarray, extrinsic_v_2_c: np.ndarray,
               keep_ratio: float) -> np.ndarray:
    """subsample_Lidar_val.py: every pixel back-projected, into the Velodyne frame, the ones
    deeper than 0.1 m binned by pitch, and the kept points projected back into the image."""
    h, w = depth_map.shape
    xs, ys = np.meshgrid(np.arange(w), np.arange(h))
    homo = np.linalg.inv(intrinsic) @ np.stack([xs.ravel(), ys.ravel(), np.ones(h * w)]) * depth_map.ravel()
    points = (np.linalg.inv(extrinsic_v_2_c) @ np.vstack([homo, np.ones(h * w)]))[:3].T
    points = points[depth_map.ravel() > 0.1]
    pitch = np.arcsin(points[:, 2] / np.linalg.norm(points, 2, axis=1))
    angle_interval = (pitch.max() - pitch.min()) / 64.0
    angle_label = np.ceil((pitch - pitch.min()) / angle_interval)
    left = points[angle_label % (1.0 / keep_ratio) == 0]
    image = intrinsic @ (extrinsic_v_2_c @ np.vstack([left.T, np.ones(len(left))]))[:3]
    u = np.round(image[0] / image[2]).astype(int)
    v = np.round(image[1] / image[2]).astype(int)
    return pixels(depth_map.shape, v, u)


def evenly_spaced_rings(ring: np.ndarray, depth: np.ndarray, lines: int) -> np.ndarray:
    """The description of ``rings``: of the 64 lasers, the middle one of each of N equal groups."""
    chosen = [int((k + 0.5) * 64 / lines) for k in range(lines)]
    return (depth > 0) & np.isin(ring, chosen)


# --- the tests --------------------------------------------------------------------------------

def test_the_converters_rings_are_the_sweeps_lasers() -> None:
    _, depth, *_ = real_frame()
    assert (stored_rings()[depth > 0] != NO_RING).all()
    np.testing.assert_array_equal(stored_rings(), rings_here())
    assert np.unique(rings_here()[depth > 0]).tolist() == list(range(46))  # the upper 46 lasers see the image


@pytest.mark.parametrize("lines", LINES)
def test_rings_recipe_matches_its_description(lines: int) -> None:
    _, depth, camera, velo = real_frame()
    got = keep_lines(depth, lines, "rings", ring=stored_rings(), camera=camera, lidar_to_camera=velo)
    np.testing.assert_array_equal(got, evenly_spaced_rings(rings_here(), depth, lines))
    assert got.any()


@pytest.mark.parametrize("lines", LINES)
@pytest.mark.parametrize("recipe", ["ognidc", "depthprompting", "pitch-bins"])
def test_peer_recipes_match_their_published_steps(recipe: str, lines: int) -> None:
    _, depth, camera, velo = real_frame()
    got = keep_lines(depth, lines, recipe, ring=stored_rings(), camera=camera, lidar_to_camera=velo)
    ratio = lines / 64.0
    want = {"ognidc": lambda: ognidc(depth, camera.K, ratio),
            "depthprompting": lambda: depthprompting(depth, camera.K, ratio),
            "pitch-bins": lambda: pitch_bins(depth, camera.K, velo.matrix, ratio)}[recipe]()
    np.testing.assert_array_equal(got, want)
    assert 0 < got.sum() <= (depth > 0).sum()
    assert (got <= (depth > 0)).all()


def test_line_counts_each_recipe_refuses() -> None:
    _, depth, camera, velo = real_frame()
    with pytest.raises(LineProtocolError, match="must divide 64"):
        keep_lines(depth, 3, "ognidc", camera=camera)
    with pytest.raises(LineProtocolError, match="true ring"):
        keep_lines(depth, 4, "rings")
    with pytest.raises(LineProtocolError, match="extrinsics"):
        keep_lines(depth, 4, "pitch-bins", camera=camera)
    with pytest.raises(LineProtocolError, match="unknown line protocol"):
        keep_lines(depth, 4, "every-other", camera=camera)
    assert ring_choice(3, 64).tolist() == [10, 32, 53]  # rings takes any N


def measured_table() -> str:
    """The table docs/datasets/kitti.md shows: what each recipe keeps of the real frame."""
    _, depth, camera, velo = real_frame()
    rings = rings_here()
    rows = ["| recipe | N | pixels kept | true rings among them | in its N largest rings |",
            "|---|---|---|---|---|"]
    for recipe in ("rings", "ognidc", "depthprompting", "pitch-bins"):
        for lines in LINES:
            kept = keep_lines(depth, lines, recipe, ring=stored_rings(), camera=camera, lidar_to_camera=velo)
            ids, counts = np.unique(rings[kept], return_counts=True)
            named = ", ".join(map(str, ids)) if len(ids) <= 8 else f"{len(ids)}: {ids.min()}-{ids.max()}"
            top = np.sort(counts)[::-1][:lines].sum() / counts.sum()
            rows.append(f"| `{recipe}` | {lines} | {kept.sum():,} | {named} | {math.floor(100 * top)} % |")
    return "\n".join(rows)


def test_docs_table_is_measured() -> None:
    text = DOCS.read_text()
    found = re.search(r"<!-- lines-table -->\n(.*?)\n<!-- /lines-table -->", text, re.S)
    assert found, f"{DOCS} has no <!-- lines-table --> block"
    assert found.group(1) == measured_table(), f"{DOCS}: the lines table is stale; now:\n{measured_table()}"


# --- --lines through the views, on the benchmark's layout written from the shared real frames ----

_, SAMPLE = sweeps.real_samples(__file__)
needs_sample = pytest.mark.skipif(SAMPLE is None or not SAMPLE.is_dir(),
                                  reason="shared real KITTI sample not found: set MSDPN_SHARED_DATA")
VAL = "2011_09_26_drive_0002"


def convert_kitti_dc(src: Path, out: Path, *args: str) -> Path:
    result = CliRunner().invoke(main, ["convert", "kitti-dc", str(src), "--out", str(out), *args],
                                catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def kitti_dc_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The benchmark's layouts converted with the raw drives: every sequence has its true rings."""
    src = kitti_dc.write_kitti_dc(tmp_path_factory.mktemp("kitti-dc"), SAMPLE)  # type: ignore[arg-type]
    return convert_kitti_dc(src, tmp_path_factory.mktemp("store") / "dc.h5", "--raw", str(src / "raw"))


def published(recipe: str, lines: int, frame, lidar_to_camera: RigidTransform) -> np.ndarray:  # noqa: ANN001
    """What the recipe keeps of a stored frame's LiDAR image, by the steps written out above."""
    depth, K, ratio = frame.lidar_depth.astype(np.float64), frame.camera.K, lines / 64.0  # noqa: N806
    return {"rings": lambda: evenly_spaced_rings(frame.lidar_ring, depth, lines),
            "ognidc": lambda: ognidc(depth, K, ratio),
            "depthprompting": lambda: depthprompting(depth, K, ratio),
            "pitch-bins": lambda: pitch_bins(depth, K, lidar_to_camera.matrix, ratio)}[recipe]()


@needs_sample
@pytest.mark.parametrize("recipe", ["rings", "ognidc", "depthprompting", "pitch-bins"])
def test_views_lines_are_each_recipes_published_pixels(kitti_dc_store: Path, recipe: str) -> None:
    store = open_store(kitti_dc_store)
    info = store.sequences[VAL]
    for lines in (1, 4, 16):
        view = DepthView(kitti_dc_store, "val", input_method="proj-d", size=None, lines=lines, line_protocol=recipe)
        for i in range(len(view)):
            sample, frame = view[i], store[int(view.frame_indices[i])]
            want = published(recipe, lines, frame, info.lidar_to_camera)
            proj = sample["proj_d"][0].numpy()
            np.testing.assert_array_equal(proj > 0, want)  # at the stored size: the very pixels kept
            np.testing.assert_array_equal(proj[want], frame.lidar_depth[want])  # with their depth
            assert sample["depth"] is sample["proj_d"] and 0 < want.sum() < (frame.lidar_depth > 0).sum()


@needs_sample
@pytest.mark.parametrize("recipe", ["rings", "pitch-bins"])
def test_views_lines_at_another_size_are_the_kept_points_seen_by_its_camera(kitti_dc_store: Path,
                                                                            recipe: str) -> None:
    """The benchmark's crop at a quarter of its size: each kept pixel (u, v) of the stored image
    lands on pixel round(s (u - left + 1/2) - 1/2) of the sample, the nearest one kept there."""
    store = open_store(kitti_dc_store)
    view = DepthView(kitti_dc_store, "val", input_method="proj-d", size=(88, 304), crop="kitti-dc", lines=16,
                     line_protocol=recipe)
    assert view.renderer(VAL).camera.size == (88, 304)
    frame = store[int(view.frame_indices[0])]
    want_kept = published(recipe, 16, frame, store.sequences[VAL].lidar_to_camera)
    top, left = 375 - 352, (1242 - 1216) // 2
    v, u = np.nonzero(want_kept)
    col, row = np.rint(0.25 * (u - left + 0.5) - 0.5).astype(int), np.rint(0.25 * (v - top + 0.5) - 0.5).astype(int)
    inside = (col >= 0) & (col < 304) & (row >= 0) & (row < 88)
    want = np.full((88, 304), np.inf)
    np.minimum.at(want, (row[inside], col[inside]), frame.lidar_depth[v[inside], u[inside]])
    want[np.isinf(want)] = 0
    np.testing.assert_allclose(view[0]["proj_d"][0].numpy(), want, rtol=1e-6)
    assert (want > 0).sum() > 1000


@needs_sample
def test_views_refuse_lines_they_cannot_give(kitti_dc_store: Path, tmp_path: Path) -> None:
    with pytest.raises(ViewError, match="ref-d .* cannot take; use proj-d"):
        DepthView(kitti_dc_store, "val", input_method="ref-d", lines=4)
    with pytest.raises(ViewError, match="scan dropout thins"):
        DepthView(kitti_dc_store, "val", input_method="proj-d", lines=4, dropout=DropoutConfig(keep_ratio=0.5))
    with pytest.raises(ViewError, match="must divide 64"):
        DepthView(kitti_dc_store, "val", input_method="proj-d", lines=3, line_protocol="ognidc")
    with pytest.raises(ViewError, match="needs lines"):
        DepthView(kitti_dc_store, "val", input_method="proj-d", line_protocol="ognidc")
    assert DepthView(kitti_dc_store, "val", input_method="proj-d", lines=3)[0]["proj_d"].count_nonzero() > 0
    plain = make_store(tmp_path / "plain.h5", frames=2, sequences=1, size=(24, 32))
    with pytest.raises(ViewError, match=f"{plain}: sequence .* has no multi-line LiDAR"):
        DepthView(plain, "train", input_method="proj-d", lines=4)
    # the crop alone, without raw drives: no true rings and no extrinsics
    src = kitti_dc.write_kitti_dc(tmp_path / "src", SAMPLE)  # type: ignore[arg-type]
    (tmp_path / "none").mkdir()
    cropped = convert_kitti_dc(src, tmp_path / "c.h5", "--splits", "val_selection_cropped", "--raw",
                               str(tmp_path / "none"))
    with pytest.raises(ViewError, match=r"true ring.*use ognidc, depthprompting or pitch-bins \(the default"):
        DepthView(cropped, "val_selection_cropped", input_method="proj-d", lines=4)
    with pytest.raises(ViewError, match="pitch-bins needs the LiDAR's extrinsics"):
        DepthView(cropped, "val_selection_cropped", input_method="proj-d", lines=4, line_protocol="pitch-bins")
    view = DepthView(cropped, "val_selection_cropped", input_method="proj-d", lines=4, line_protocol="ognidc",
                     size=None)
    assert 0 < view[0]["proj_d"].count_nonzero() < (open_store(cropped)[0].lidar_depth > 0).sum()
