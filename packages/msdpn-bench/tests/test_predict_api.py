"""The streaming prediction API (msdpn_bench.predict): load_predictor, RigFrame, DepthFrame,
Predictor.predict_frame and predict_stream, with the PyTorch and the ONNX backend; the export's
metadata carries what rendering needs (input method, size, crop, depth range)."""

from __future__ import annotations

import gc
import json
import threading
import tracemalloc
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import onnx
import pytest
from click.testing import CliRunner
from msdpn_bench.checkpoint import load_checkpoint, save_checkpoint
from msdpn_bench.cli import main
from msdpn_bench.predict import (
    DepthFrame,
    PredictError,
    Predictor,
    RigFrame,
    load_predictor,
)
from msdpn_bench.predict.onnx_runtime import OnnxModelError
from msdpn_bench.predict.pipeline import Behind, ahead
from msdpn_bench.predict.sources import frame_from_store
from msdpn_data.handle import DatasetHandle
from msdpn_data.store import open_store

pytestmark = pytest.mark.usefixtures("one_thread")

CROP = (4, 8, 40, 56)


def frames_of(store_path: Path, indices: list[int]) -> Iterator[RigFrame]:
    store = open_store(store_path)
    for i in indices:
        f = store[i]
        yield RigFrame(rgb=f.rgb, scan=f.scan, rig=store.sequences[f.sequence], stamp=f.timestamp,
                       frame_id="cam", index=i, name=f"frame {i}")


def test_stream_and_frame_give_single_frame_predict(checkpoint: Path, tiny_store: Path) -> None:
    predictor = load_predictor(checkpoint=checkpoint)
    assert isinstance(predictor, Predictor) and predictor.backend == "pytorch"
    outs = list(predictor.predict_stream(frames_of(tiny_store, list(range(16)))))
    assert [o.frame.index for o in outs] == list(range(16))
    dataset = DatasetHandle(tiny_store)
    for out in outs:
        assert isinstance(out, DepthFrame) and out.depth.dtype == np.float32 and out.depth.shape == (48, 64)
        assert set(out.timings) == {"read", "render", "model"} and all(v >= 0 for v in out.timings.values())
        # what single-frame predict computes for the same store frame (with its ground truth)
        single = predictor.predict_frame(frame_from_store(dataset, out.frame.index))
        assert np.array_equal(out.depth, single.depth)
        assert np.array_equal(predictor.predict_frame(out.frame).depth, single.depth)
        assert out.camera == single.camera
        lo, hi = predictor.depth_range
        assert lo <= out.depth.min() and out.depth.max() <= hi


def test_stream_errors_reach_the_caller_and_stop_the_thread(checkpoint: Path, tiny_store: Path) -> None:
    predictor = load_predictor(checkpoint=checkpoint)
    before = threading.active_count()

    def broken() -> Iterator[RigFrame]:
        yield from frames_of(tiny_store, [0, 1])
        raise PredictError("the source broke")

    got = []
    with pytest.raises(PredictError, match="the source broke"):
        for out in predictor.predict_stream(broken()):
            got.append(out.frame.index)
    assert got == [0, 1]
    # a frame whose image is not its rig's size: one line naming the frame
    frame = next(frames_of(tiny_store, [3]))
    bad = RigFrame(rgb=frame.rgb[:40], scan=frame.scan, rig=frame.rig, name="frame 3")
    with pytest.raises(PredictError, match="frame 3: image is 64x40 but the rig's camera is 64x48"):
        list(predictor.predict_stream([bad]))
    # stopping early closes the source and ends the render thread
    closed = []

    def endless() -> Iterator[RigFrame]:
        try:
            while True:
                yield frame
        finally:
            closed.append(True)

    stream = predictor.predict_stream(endless())
    for k, _ in enumerate(stream):
        if k == 3:
            break
    stream.close()
    assert closed == [True] and threading.active_count() == before


def test_memory_stays_flat_however_long_the_stream(checkpoint: Path, tiny_store: Path) -> None:
    predictor = load_predictor(checkpoint=checkpoint)
    first = next(frames_of(tiny_store, [0]))

    def peak(n: int) -> int:
        frames = (RigFrame(rgb=first.rgb.copy(), scan=first.scan, rig=first.rig, index=i) for i in range(n))
        gc.collect()
        tracemalloc.start()
        for out in predictor.predict_stream(frames):
            del out
        _, top = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return top

    peak(5)  # warm-up: the renderer, the allocator
    short, long = peak(20), peak(200)
    # ten times the frames, the same peak: a frame held for each would add 9 KB (1.8 MB in all)
    assert long < short + 64 * 1024, (short, long)


def test_pipeline_threads_pass_errors_on() -> None:
    assert list(ahead(range(5), lambda x: x * 2, size=1)) == [0, 2, 4, 6, 8]
    done = []
    with Behind(done.append, size=1) as behind:
        for i in range(5):
            behind.put(i)
    assert done == [0, 1, 2, 3, 4]

    def fail(x: int) -> None:
        raise ValueError(f"cannot write {x}")

    with pytest.raises(ValueError, match="cannot write 0"), Behind(fail) as behind:
        for i in range(100):
            behind.put(i)


@pytest.fixture(scope="module")
def cropped(checkpoint: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The trained checkpoint with a training view that crops before resizing, and its ONNX export."""
    root = tmp_path_factory.mktemp("cropped")
    ckpt = load_checkpoint(checkpoint)
    meta = json.loads(json.dumps(ckpt.meta))
    meta["config"]["data"]["crop"] = list(CROP)
    path = save_checkpoint(root / "cropped.safetensors", model_state=ckpt.model_state, meta=meta)
    res = CliRunner().invoke(main, ["export", "--checkpoint", str(path), "--format", "onnx",
                                    "--out", str(root / "cropped.onnx")])
    assert res.exit_code == 0, res.output
    return path, root / "cropped.onnx"


def test_export_metadata_carries_what_rendering_needs(cropped: tuple[Path, Path]) -> None:
    path, onnx_path = cropped
    meta = json.loads({p.key: p.value for p in onnx.load(str(onnx_path)).metadata_props}["msdpn"])
    assert meta["input_method"] == "ref-d" and meta["size"] == [48, 64] and meta["crop"] == list(CROP)
    assert meta["depth_range"] == list(load_checkpoint(path).meta["depth_range"])
    torch_p, onnx_p = load_predictor(checkpoint=path), load_predictor(onnx=onnx_path)
    assert onnx_p.backend == "onnxruntime"
    assert onnx_p.config.data.crop == torch_p.config.data.crop == CROP
    assert onnx_p.config.size == torch_p.config.size and onnx_p.depth_range == torch_p.depth_range
    assert onnx_p.input_method == torch_p.input_method


def test_the_two_backends_agree(cropped: tuple[Path, Path], tiny_store: Path) -> None:
    path, onnx_path = cropped
    torch_p, onnx_p = load_predictor(checkpoint=path), load_predictor(onnx=onnx_path)
    worst = 0.0
    for a, b in zip(torch_p.predict_stream(frames_of(tiny_store, list(range(16)))),
                    onnx_p.predict_stream(frames_of(tiny_store, list(range(16)))), strict=True):
        assert a.camera == b.camera and a.camera.width == 64  # the crop, then the resize
        assert a.camera.cx != next(frames_of(tiny_store, [0])).rig.camera.cx
        worst = max(worst, float(np.abs(a.depth - b.depth).max()))
    assert worst <= 1e-3  # the export's own check (msdpn_bench.export.TOLERANCE)


def test_an_export_without_render_metadata_is_refused(cropped: tuple[Path, Path], tmp_path: Path) -> None:
    _, onnx_path = cropped
    proto = onnx.load(str(onnx_path))
    entry = next(p for p in proto.metadata_props if p.key == "msdpn")
    meta = json.loads(entry.value)
    del meta["crop"], meta["size"]
    entry.value = json.dumps(meta)
    onnx.save(proto, str(tmp_path / "old.onnx"))
    with pytest.raises(OnnxModelError, match="old.onnx: its metadata lacks size, crop"):
        load_predictor(onnx=tmp_path / "old.onnx")
    with pytest.raises(PredictError, match="either checkpoint= or onnx="):
        load_predictor()
