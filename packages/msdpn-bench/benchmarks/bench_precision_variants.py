"""Each precision variant of one model against eager fp32, in the same run (issue 31).

The 2-stage MSDPN (ref-d, untrained weights: a forward costs what a trained one's does) at
228x304, batch 1, on one frame rendered as ``predict`` renders it: eager fp32, eager bf16 (where
the CPU has AVX512_BF16 or AMX; elsewhere it is left out, as ``--precision auto`` leaves it
out), its ONNX export on onnxruntime, and the export quantized to INT8
(``export --quantize int8``, calibrated on 8 frames of a scratch store at the model's size). The
variants take turns frame by frame (``Predictor.predict_sample``, each warmed up once), so that
a slow spell of the shared machine slows each alike; each variant's median over ``ROUNDS``
rounds is divided by eager fp32's. The load average before and after is printed with the CPU's
model and flags.

Targets, when measuring (``--benchmark-enable``): ONNX fp32 at most 1.0x eager fp32, and INT8
at most 0.5x (the issue's goal: half the latency). ``MSDPN_BENCH_ROUNDS`` (default 8) sets the
rounds. In the ordinary suite one round at 32x32 with a 1-stage MSDPN runs, unchecked.
"""

from __future__ import annotations

import os
import time
from datetime import date
from pathlib import Path

import numpy as np
import pytest
import torch
from msdpn_bench.export import export
from msdpn_bench.predict.loading import load_predictor, with_precision
from msdpn_bench.predict.precision import bf16_missing, difference
from msdpn_bench.predict.sources import StoreFrames
from msdpn_bench.speed import cpu_summary
from msdpn_bench.testing import untrained_checkpoint
from msdpn_data.handle import DatasetHandle
from msdpn_data.scratch import make_store

SIZE = (228, 304)
ROUNDS = int(os.environ.get("MSDPN_BENCH_ROUNDS", "8"))
TARGETS = {"onnx-fp32": 1.0, "onnx-int8": 0.5}


def _measuring(request: pytest.FixtureRequest) -> bool:
    options = request.config.getoption
    return bool(options("benchmark_enable") or not options("benchmark_disable"))


def test_precision_variants_against_eager_fp32(request: pytest.FixtureRequest, tmp_path: Path) -> None:
    measuring = _measuring(request)
    size, stages, rounds = (SIZE, 2, ROUNDS) if measuring else ((32, 32), 1, 1)
    ckpt = untrained_checkpoint(tmp_path / "msdpn.safetensors", model="msdpn", input_method="ref-d", size=size,
                                model_args={"stages": stages}, preset="paper")
    store = make_store(tmp_path / "calibration.h5", frames=8, size=size)
    int8 = export(ckpt, "onnx", tmp_path / "msdpn.int8.onnx", quantize="int8", calibrate=store, calibrate_frames=8)
    fp32 = tmp_path / "fp32.onnx"
    export(ckpt, "onnx", fp32)
    variants = {"eager-fp32": load_predictor(checkpoint=ckpt)}
    if bf16_missing(torch.device("cpu")) is None:
        variants["eager-bf16"] = with_precision(load_predictor(checkpoint=ckpt), "bf16")
    variants |= {"onnx-fp32": load_predictor(onnx=fp32), "onnx-int8": load_predictor(onnx=int8.path)}
    handle = DatasetHandle(store)
    frame = next(iter(StoreFrames(handle, split="train")))
    sample = variants["eager-fp32"].render_frame(frame).sample
    handle.close()
    depths = {k: v.predict_sample(sample) for k, v in variants.items()}  # warm-up
    load_before = os.getloadavg()
    times: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(rounds):
        for name, predictor in variants.items():
            start = time.perf_counter()
            predictor.predict_sample(sample)
            times[name].append(time.perf_counter() - start)
    load_after = os.getloadavg()
    eager = float(np.median(times["eager-fp32"]))
    ratios = {k: float(np.median(v)) / eager for k, v in times.items()}
    best = {k: min(v) / min(times["eager-fp32"]) for k, v in times.items()}
    diffs = {k: difference(d, depths["eager-fp32"]) for k, d in depths.items()}
    h, w = size
    print(f"\nprecision variants, msdpn {stages}-stage ref-d {h}x{w}, batch 1, {rounds} rounds, {cpu_summary()}, torch "
          f"threads {torch.get_num_threads()}, {date.today().isoformat()}, load average {load_before[0]:.1f} -> "
          f"{load_after[0]:.1f}:")
    for k in variants:
        print(f"  {k}: median {np.median(times[k]) * 1e3:.1f} ms, best {min(times[k]) * 1e3:.1f} ms; against eager fp32 "
              f"{ratios[k]:.3f} (median), {best[k]:.3f} (best); depth {diffs[k]:.3%} from eager fp32's")
    if measuring:
        for name, target in TARGETS.items():
            assert ratios[name] <= target, (name, ratios)
