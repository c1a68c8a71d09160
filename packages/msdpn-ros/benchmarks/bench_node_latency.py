"""The node's latency, image stamp to depth received, against the model's bare forward.

A 2-stage MSDPN (ref-d, untrained weights) predicting at 228x304, batch 1, from 640x480 rgb8
images and 1081-beam scans, through a real roscore on 127.0.0.1, eager (``--checkpoint
--precision fp32``), ONNX (``--onnx``, the file ``msdpn-bench export`` writes of it) and, at
``--precision auto`` (the node's default), its INT8 export (``--quantize int8``, calibrated on a
scratch store) against the checkpoint it came from: there the client first sends the frames of
auto's trial, reads the variant the node chose from its log, and then times the latency against
that variant's bare forward (the INT8 file's session, or the eager model). The client
(:mod:`msdpn_test_helpers.ros.client`, ``latency``) publishes a scan and an image stamped now, waits
for the depth, and between two frames times the same backend's bare forward in its own process
(eager: ``model(rgb, depth)`` under ``inference_mode``; ONNX: the onnxruntime session the node
runs; torch's and onnxruntime's default threads in both): the two alternate, so both see the
same load. The node is idle while the bare forward runs, and the client waits
while the node works. ``extra_info``: ``latency_p50_ms`` / ``latency_p95_ms``, the bare forward's
``bare_p50_ms`` / ``bare_p95_ms``, and the ratios ``p50_to_bare`` and ``p95_to_bare`` (each
percentile over the same percentile of the bare forward); at most 1.3 is the target (asserted).

Measure with::

    pytest packages/msdpn-ros/benchmarks/bench_node_latency.py --benchmark-enable -s

In the ordinary suite it runs once at 48x64 from 128x96 images, 2 frames: a smoke test.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from msdpn_bench.export import export
from msdpn_bench.predict.precision import TRIAL_FRAMES
from msdpn_bench.testing import untrained_checkpoint
from msdpn_core.calibration import LaserSpec, Rig, write_rig
from msdpn_core.camera import PinholeCamera
from msdpn_core.transform import RigidTransform
from msdpn_data.scratch import make_store
from msdpn_data.testing import bags as fr
from msdpn_test_helpers.ros.processes import client, node, ros_unavailable, roscore

NO_ROS = ros_unavailable()
TARGET = 1.3
#: (model size, image size, frames timed, frames not timed) measured and as a smoke test.
MEASURED = ((228, 304), (480, 640), 40, 3)
SMOKE = ((48, 64), (96, 128), 2, 1)


@pytest.mark.slow
@pytest.mark.skipif(NO_ROS is not None, reason=f"ROS 1 is not installed: {NO_ROS}")
@pytest.mark.parametrize("kind", ["checkpoint", "onnx", "auto"], ids=["eager", "onnx", "auto-int8"])
def test_node_latency_against_the_bare_forward(benchmark, tmp_path: Path, kind: str) -> None:  # noqa: ANN001
    size, (height, width), frames, warmup = MEASURED if benchmark.enabled else SMOKE
    checkpoint = weights = untrained_checkpoint(tmp_path / "msdpn.safetensors", input_method="ref-d", size=size,
                                                model_args={"stages": 2})
    if kind == "onnx":
        pytest.importorskip("onnxruntime")
        weights = export(weights, "onnx", tmp_path / "msdpn.onnx").path
    if kind == "auto":
        pytest.importorskip("onnxruntime")
        store = make_store(tmp_path / "calibration.h5", frames=8, size=size)
        weights = export(weights, "onnx", tmp_path / "msdpn.int8.onnx", quantize="int8", calibrate=store).path
    scene = fr.Scene(width=width, height=height, beams=1081, frames=1, fx_scale=0.95)
    bag = fr.write_bag(tmp_path / "frame.bag", fr.BagSpec(fmt="ros1", depth=None, camera_info=False,
                                                          tf_static=False, scene=scene))
    laser = LaserSpec(scene.angle_min, scene.angle_increment, scene.beams, 0.02, 20.0)
    write_rig(tmp_path / "rig.yaml", Rig(PinholeCamera.from_matrix(scene.K, width, height),
                                         RigidTransform.from_matrix(fr.laser_to_optical()), laser))
    out = tmp_path / "latency.npz"
    with roscore(tmp_path / "ros") as env:
        if not benchmark.enabled:  # the smoke test on one thread: no OpenMP spinning against other jobs
            env = env | {"OMP_NUM_THREADS": "1"}
        flag = "onnx" if kind == "auto" else kind
        precision = ["--precision", "fp32"] if kind == "checkpoint" else []
        log = tmp_path / "node.log"
        with node(env, [f"--{flag}", str(weights), *precision, "--rig", str(tmp_path / "rig.yaml"),
                        "--image-topic", fr.COLOR_TOPIC, "--scan-topic", fr.SCAN_TOPIC], log):

            def send(count: int, bare: Path | None, skip: int) -> None:
                res = client(env, ["latency", "--bag", str(bag), "--out", str(out), "--image-topic", fr.COLOR_TOPIC,
                                   "--wait", fr.COLOR_TOPIC, "--wait", fr.SCAN_TOPIC, "--frames", str(count),
                                   "--warmup", str(skip), *(["--bare", str(bare)] if bare else [])], timeout=1200)
                assert res.returncode == 0, res.stderr[-3000:] + log.read_text()[-3000:]

            chosen = None
            if kind == "auto":  # auto's trial, then the variant it chose
                send(1, None, TRIAL_FRAMES)
                chosen = re.search(r"precision auto: (\w+) ", log.read_text()).group(1)
                weights = weights if chosen == "int8" else checkpoint
            benchmark.pedantic(lambda: send(frames, weights, warmup), rounds=1, iterations=1)
    with np.load(out) as data:
        latency, bare = data["latency"], data["bare"]
    assert len(latency) == len(bare) == frames and (latency > 0).all()
    lat50, lat95 = (float(x) for x in np.percentile(latency, [50, 95]))
    bare50, bare95 = (float(x) for x in np.percentile(bare, [50, 95]))
    if benchmark.enabled:
        info = {"latency_p50_ms": round(lat50 * 1e3, 1), "latency_p95_ms": round(lat95 * 1e3, 1),
                "bare_p50_ms": round(bare50 * 1e3, 1), "bare_p95_ms": round(bare95 * 1e3, 1),
                "p50_to_bare": round(lat50 / bare50, 3), "p95_to_bare": round(lat95 / bare95, 3),
                "frames": frames, "size": list(size), "image": [height, width],
                "backend": {"checkpoint": "eager", "onnx": "onnx"}.get(kind, f"auto: {chosen}"),
                "torch_threads": torch.get_num_threads(), "load_average": os.getloadavg()[0]}
        benchmark.extra_info.update(info)
        print(f"\nmsdpn-ros latency ({info['backend']}, {size[0]}x{size[1]} from {height}x{width}, {frames} frames): {info}")
        assert lat50 / bare50 <= TARGET and lat95 / bare95 <= TARGET, info
