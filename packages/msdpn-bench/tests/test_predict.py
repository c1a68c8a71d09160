"""msdpn-bench predict: a store frame and the same frame as image + scan + rig files give the
same depth; the 16-bit PNG, .npy and side-by-side picture; one-line errors for bad input."""

from __future__ import annotations

import json
import os
import pickle
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from click.testing import CliRunner
from msdpn_bench.checkpoint import load_checkpoint
from msdpn_bench.cli import main
from msdpn_bench.pictures import BAR_WIDTH, GAP, TITLE_HEIGHT
from msdpn_bench.predict.outputs import OUTPUTS
from msdpn_core.calibration import LaserSpec, Rig, write_rig
from msdpn_data.colour import COLOUR_MAPS
from msdpn_data.store import open_store
from msdpn_test_helpers.disk import SmallDisk
from safetensors.torch import save_file

pytestmark = pytest.mark.usefixtures("one_thread")

FRAME = 3


class _RunsCode:
    """A pickle that runs a shell command when loaded without weights_only."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (os.system, (self.command,))


@pytest.fixture(scope="module")
def files(tiny_store: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Frame FRAME of the tiny store as a PNG, a scan in three formats, a rig file and a 16-bit
    millimetre ground-truth PNG."""
    root = tmp_path_factory.mktemp("frame")
    store = open_store(tiny_store)
    frame = store[FRAME]
    store.close()
    paths = {"image": root / "image.png", "gt": root / "gt.png", "rig": root / "rig.yaml",
             "csv": root / "scan.csv", "npy": root / "scan.npy", "json": root / "scan.json"}
    cv2.imwrite(str(paths["image"]), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(paths["gt"]), np.rint(frame.depth * 1000).astype(np.uint16))
    scan = frame.scan
    write_rig(paths["rig"], Rig(frame.camera, frame.laser_to_camera, LaserSpec.from_scan(scan), frame.gravity))
    ranges = [float(r) for r in scan.ranges]
    paths["csv"].write_text("# ranges in metres\n" + "\n".join(",".join(repr(r) for r in ranges[i:i + 10]) + ","
                                                               for i in range(0, len(ranges), 10)) + "\n")
    np.save(paths["npy"], scan.ranges)
    paths["json"].write_text(json.dumps({"angle_min": scan.angle_min, "angle_increment": scan.angle_increment,
                                         "ranges": ranges}))
    return paths


def _outputs(out: Path, panels: int) -> np.ndarray:
    depth = np.load(out / "depth_m.npy")
    assert depth.dtype == np.float32 and depth.shape == (48, 64) and np.isfinite(depth).all()
    png = cv2.imread(str(out / "depth_mm.png"), cv2.IMREAD_UNCHANGED)
    # millimetres rounded from the float64 product: float32's can land on the other side of a .5
    assert png.dtype == np.uint16 and np.array_equal(png, np.rint(depth.astype(np.float64) * 1000).astype(np.uint16))
    preview = cv2.imread(str(out / "preview.png"))
    # the depth panels and their colour bar; with ground truth (4 panels), the error and its bar
    images, bars = (panels + 1, 2) if panels == 4 else (panels, 1)
    assert preview.shape == (TITLE_HEIGHT + 48, images * 64 + bars * BAR_WIDTH + (images + bars - 1) * GAP, 3)
    bar = preview[TITLE_HEIGHT:, panels * (64 + GAP) + 2]  # the depth bar's gradient, BGR: far at the top
    np.testing.assert_array_equal(bar[5], COLOUR_MAPS["turbo"][-1, ::-1])
    np.testing.assert_array_equal(bar[48 - 6], COLOUR_MAPS["turbo"][0, ::-1])
    meta = json.loads((out / "prediction.json").read_text())
    assert meta["input_method"] == "ref-d" and meta["size"] == [48, 64] and meta["camera"]["width"] == 64
    return depth


def test_store_frame_and_files_give_the_same_depth(checkpoint: Path, tiny_store: Path, files: dict[str, Path],
                                                   tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(main, ["predict", "--checkpoint", str(checkpoint), "--store", str(tiny_store),
                               "--frame", str(FRAME), "--out", str(tmp_path / "store")])
    assert res.exit_code == 0, res.output
    from_store = _outputs(tmp_path / "store", panels=4)
    for fmt in ("csv", "npy", "json"):
        out = tmp_path / fmt
        res = runner.invoke(main, ["predict", "--checkpoint", str(checkpoint), "--image", str(files["image"]),
                                   "--scan", str(files[fmt]), "--rig", str(files["rig"]), "--gt", str(files["gt"]),
                                   "--out", str(out)])
        assert res.exit_code == 0, res.output
        assert np.array_equal(_outputs(out, panels=4), from_store), fmt
    res = runner.invoke(main, ["predict", "--checkpoint", str(checkpoint), "--image", str(files["image"]),
                               "--scan", str(files["npy"]), "--rig", str(files["rig"]), "--out", str(tmp_path / "nogt")])
    assert res.exit_code == 0, res.output
    assert np.array_equal(_outputs(tmp_path / "nogt", panels=3), from_store)

    # the same weights as a bare state dict: safetensors, and a torch file read with weights_only
    state = load_checkpoint(checkpoint).model_state
    save_file(state, str(tmp_path / "w.safetensors"))
    torch.save(state, tmp_path / "w.pt")
    for weights in ("w.safetensors", "w.pt"):
        res = runner.invoke(main, ["predict", "--model", "example-unet", "--weights", str(tmp_path / weights),
                                   "--input-method", "ref-d", "--store", str(tiny_store), "--frame", str(FRAME),
                                   "--out", str(tmp_path / f"out-{weights}")])
        assert res.exit_code == 0, res.output
        assert np.array_equal(_outputs(tmp_path / f"out-{weights}", panels=4), from_store)
    # another size than the training one: one warning naming both; the depth still comes out at the
    # camera's size, or at the size the model ran at with --output-size model
    small = ["predict", "--checkpoint", str(checkpoint), "--store", str(tiny_store), "--frame", str(FRAME),
             "--size", "24x32"]
    res = runner.invoke(main, [*small, "--out", str(tmp_path / "small")])
    assert res.exit_code == 0 and np.load(tmp_path / "small" / "depth_m.npy").shape == (48, 64), res.output
    warnings = [line for line in res.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and f"--size 24x32 differs from {checkpoint}'s training size, 48x64" in warnings[0]
    res = runner.invoke(main, [*small, "--output-size", "model", "--out", str(tmp_path / "model")])
    assert res.exit_code == 0 and np.load(tmp_path / "model" / "depth_m.npy").shape == (24, 32), res.output
    assert json.loads((tmp_path / "model" / "prediction.json").read_text())["camera"]["width"] == 32
    res = runner.invoke(main, ["predict", "--checkpoint", str(checkpoint), "--store", str(tiny_store), "--frame",
                               str(FRAME), "--size", "48x64", "--out", str(tmp_path / "same")])
    assert res.exit_code == 0 and "warning" not in res.stderr, res.output  # the training size: no word


def test_a_predict_that_fails_leaves_the_previous_outputs(checkpoint: Path, tiny_store: Path,
                                                         small_disk: SmallDisk) -> None:
    out = small_disk.path / "pred"
    args = [sys.executable, "-m", "msdpn_bench.cli", "predict", "--checkpoint", str(checkpoint), "--store",
            str(tiny_store), "--out", str(out)]
    res = CliRunner().invoke(main, [*args[3:], "--frame", "0"])
    assert res.exit_code == 0, res.output
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(before) == sorted(OUTPUTS)
    # another frame's outputs on a full disk: refused at the first file, every previous one kept
    small_disk.fill(0)
    failed = small_disk.run([*args, "--frame", str(FRAME)])
    assert failed.returncode == 1, failed.stdout + failed.stderr
    lines = failed.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {out / OUTPUTS[0]}: "), failed.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # byte for byte, no temporary file
    small_disk.free()
    done = small_disk.run([*args, "--frame", str(FRAME)])
    assert done.returncode == 0, done.stderr
    after = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sorted(after) == sorted(OUTPUTS) and all(after[k] != before[k] for k in OUTPUTS)


def test_bad_input_is_one_line(checkpoint: Path, tiny_store: Path, files: dict[str, Path], tmp_path: Path, one_line_error) -> None:
    runner = CliRunner()
    ck = ["predict", "--checkpoint", str(checkpoint), "--out", str(tmp_path / "o")]
    frame = ["--image", str(files["image"]), "--rig", str(files["rig"])]
    short = tmp_path / "short.csv"
    short.write_text("1.0, 2.0, 3.0\n")
    one_line_error(runner.invoke(main, [*ck, *frame, "--scan", str(short)]), "short.csv", "3 ranges", "181 beams")
    word = tmp_path / "word.csv"
    word.write_text("1.0\nfar\n")
    one_line_error(runner.invoke(main, [*ck, *frame, "--scan", str(word)]), "word.csv", "line 2", "'far'")
    tilted = tmp_path / "tilted.json"
    tilted.write_text(json.dumps({"angle_min": 0.5, "ranges": [1.0] * 181}))
    one_line_error(runner.invoke(main, [*ck, *frame, "--scan", str(tilted)]), "tilted.json", "angle_min", "rig")
    big = tmp_path / "big.png"
    cv2.imwrite(str(big), np.zeros((50, 64, 3), np.uint8))
    one_line_error(runner.invoke(main, [*ck, "--image", str(big), "--rig", str(files["rig"]), "--scan",
                                         str(files["npy"])]), "big.png", "50x64", "48x64 (HxW)")
    one_line_error(runner.invoke(main, [*ck, "--image", str(files["image"]), "--scan", str(files["npy"])]),
                    "--rig")
    one_line_error(runner.invoke(main, [*ck, "--store", str(tiny_store), "--frame", "99"]), "frame 99", "16 frames")
    one_line_error(runner.invoke(main, [*ck, "--model", "example-unet", "--store", str(tiny_store), "--frame", "1"]),
                    "not both")
    one_line_error(runner.invoke(main, ["predict", "--model", "example-unet", "--weights", str(checkpoint),
                                         "--store", str(tiny_store), "--frame", "1"]), "pass it with --checkpoint")
    marker = tmp_path / "ran"
    with open(tmp_path / "evil.pt", "wb") as fh:
        pickle.dump({"conv.weight": _RunsCode(f"touch {marker}")}, fh)
    one_line_error(runner.invoke(main, ["predict", "--model", "example-unet", "--weights", str(tmp_path / "evil.pt"),
                                         "--store", str(tiny_store), "--frame", "1"]), "evil.pt", "could run code")
    assert not marker.exists()
    one_line_error(runner.invoke(main, ["predict", "--model", "nope", "--weights", str(checkpoint),
                                         "--store", str(tiny_store), "--frame", "1"]), "unknown model 'nope'")
