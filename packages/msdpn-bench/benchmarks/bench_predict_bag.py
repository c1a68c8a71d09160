"""``msdpn-bench predict --bag`` frames/s against the bare forward of the same model (issue 24).

Target: with the 2-stage MSDPN (ref-d) at 228x304, batch 1, ``predict --bag`` writes an MCAP
at no less than 0.9x the rate of the model's bare forward, for the eager PyTorch model and for
its ONNX export (onnxruntime) alike: reading the bag, rendering ref-d and writing the depth,
camera info and preview overlap the model (docs/predict-export.md).

The recording is a ROS 1 bag of 640x480 ``rgb8`` images, their CameraInfo, ``/tf_static`` and
1081-beam scans at 40 Hz (msdpn_data.testing.bags). The model has random weights (a forward
costs the same). Each of ``ROUNDS`` rounds measures the bare forward (``FRAMES`` calls on one
rendered frame already in memory, in inference mode) and then ``predict --bag`` on ``FRAMES``
frames in the same process, one right after the other, so that a slow spell of the shared
machine slows both alike. ``predict``'s rate is the summary's ``steady_frames_per_s``: frames
written per second once the first is out, the throughput a long recording approaches, against
the bare forward's, which is measured after a warm-up call too. The first frame carries the
model's one-time warm-up (oneDNN or onnxruntime setting up kernels and memory: about one
forward more), so the summary's ``frames_per_s`` over the whole stream, ``first_frame_s`` and
``setup_s`` (loading the model, indexing the bag) are printed beside it. The median over the
rounds of each round's ratio is checked (short rounds, paired: on a machine whose other jobs
come and go, a ratio of two runs minutes apart measures them instead), and the ratio of the
fastest rounds is printed beside it. ``pytest
packages/msdpn-bench/benchmarks/bench_predict_bag.py --benchmark-enable -s`` measures; in the
test suite one tiny round runs (a 1-stage MSDPN at 32x32, 2 frames of 64x48) and the ratio is
left unchecked.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.export import export
from msdpn_bench.predict import load_predictor
from msdpn_bench.predict.sources import BagFrames
from msdpn_bench.run_models import accepts_sparse, model_inputs
from msdpn_bench.testing import untrained_checkpoint
from msdpn_data.ros.bag import RosbagOptions
from msdpn_data.testing import bags as fr

SIZE = (228, 304)
FRAMES = int(os.environ.get("MSDPN_BENCH_FRAMES", "12"))
ROUNDS = int(os.environ.get("MSDPN_BENCH_ROUNDS", "4"))
TARGET_RATIO = 0.9


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _measuring(request: pytest.FixtureRequest) -> bool:
    options = request.config.getoption
    return bool(options("benchmark_enable") or not options("benchmark_disable"))


@pytest.fixture(scope="module")
def setup(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The checkpoint, its ONNX export and the recording, at the measured or the smoke size."""
    measuring = _measuring(request)
    size, frames, stages = (SIZE, FRAMES, 2) if measuring else ((32, 32), 2, 1)
    root = tmp_path_factory.mktemp("predict-bag")
    ckpt = untrained_checkpoint(root / "msdpn.safetensors", model="msdpn", input_method="ref-d", size=size,
                                model_args={"stages": stages}, depth_range=(0.1, 10.0), preset="paper")
    onnx = export(ckpt, "onnx", root / "msdpn.onnx").path
    scene = (fr.Scene(width=640, height=480, beams=1081, frames=frames, fx_scale=0.95) if measuring
             else fr.Scene(frames=frames))
    bag = fr.write_bag(root / "robot.bag", fr.BagSpec(fmt="ros1", depth=None, scene=scene))
    return {"checkpoint": ckpt, "onnx": onnx, "bag": bag, "frames": frames, "size": size, "root": root,
            "stages": stages, "image": (scene.width, scene.height)}


def bare_rate(predictor, bag: Path, frames: int) -> float:  # noqa: ANN001
    """Forwards per second of the predictor's model on one rendered frame already in memory."""
    frame = next(iter(BagFrames([bag], RosbagOptions())))
    sample = predictor.render_frame(frame).sample
    batch = {k: v[None] for k, v in sample.items() if isinstance(v, torch.Tensor)}
    args, kwargs, _ = model_inputs(batch, predictor.input_method, predictor.device,
                                   sparse=accepts_sparse(predictor.model))
    with torch.inference_mode():
        predictor.model(*args, **kwargs)  # warm-up: allocator, oneDNN primitives, ORT arena
        start = time.perf_counter()
        for _ in range(frames):
            predictor.model(*args, **kwargs)
        return frames / (time.perf_counter() - start)


def predict_rate(flag: str, weights: Path, bag: Path, out: Path) -> dict:
    """``msdpn-bench predict FLAG WEIGHTS --bag BAG --out OUT.mcap``: its summary."""
    out.unlink(missing_ok=True)
    res = CliRunner().invoke(main, ["predict", flag, str(weights), "--bag", str(bag), "--out", str(out),
                                    "--no-progress"])
    assert res.exit_code == 0, res.output
    return json.loads(out.with_name(out.stem + ".summary.json").read_text())


@pytest.mark.parametrize("backend", ["eager", "onnx"])
def test_predict_bag_keeps_up_with_the_bare_forward(request: pytest.FixtureRequest, setup: dict,
                                                    backend: str) -> None:
    measuring = _measuring(request)
    flag, weights = ("--checkpoint", setup["checkpoint"]) if backend == "eager" else ("--onnx", setup["onnx"])
    predictor = load_predictor(**{flag[2:]: weights})
    bare, streamed, summaries = [], [], []
    for _ in range(ROUNDS if measuring else 1):
        bare.append(bare_rate(predictor, setup["bag"], setup["frames"]))
        summary = predict_rate(flag, weights, setup["bag"], setup["root"] / f"{backend}.mcap")
        assert summary["frames_written"] == setup["frames"]
        streamed.append(summary["steady_frames_per_s"])
        summaries.append(summary)
    ratio = float(np.median([p / b for p, b in zip(streamed, bare, strict=True)]))
    best = max(streamed) / max(bare)
    t = summaries[-1]["timings_ms"]
    whole = [round(x["frames_per_s"], 3) for x in summaries]
    first = [round(x["first_frame_s"], 2) for x in summaries]
    h, w = setup["size"]
    print(f"\npredict --bag, msdpn {setup['stages']}-stage ref-d {h}x{w}, {backend}: {max(streamed):.2f} frames/s against "
          f"the bare forward's {max(bare):.2f}/s (fastest rounds: ratio {best:.3f}); median ratio of the rounds "
          f"{ratio:.3f} (rounds: bare "
          f"{', '.join(f'{r:.2f}' for r in bare)}; predict {', '.join(f'{r:.2f}' for r in streamed)}); per frame "
          f"p50 read {t['read']['p50']} ms, render {t['render']['p50']} ms, model {t['model']['p50']} ms, write "
          f"{t['write']['p50']} ms; over the whole stream {whole} frames/s, first frame after {first} s; setup "
          f"{summaries[-1]['setup_s']} s; {setup['frames']} frames of "
          f"{setup['image'][0]}x{setup['image'][1]}; "
          f"{cpu_model()}, {os.cpu_count()} CPUs, torch threads "
          f"{torch.get_num_threads()}")
    if measuring:
        assert ratio >= TARGET_RATIO
