"""The other end of the node in tests: plays a real ROS 1 bag into it and records what it publishes.

Run as ``python -m msdpn_test_helpers.ros.client MODE --bag BAG --out OUT.npz ...`` in a roscore's
environment (:mod:`msdpn_test_helpers.ros.processes`). Messages are published byte for byte as the bag
holds them (deserialised with the ROS 1 classes, re-serialised by rospy), on the bag's topics,
``/tf_static`` latched as a robot's static broadcaster latches it. Modes:

- ``lockstep``: before each image, wait for the last image's outcome: its depth, or one more
  frame skipped on ``/diagnostics`` (or ``--frame-timeout``), so the node never has a stale pair;
- ``burst``: publish everything at once, then wait for the last image's depth;
- ``latency``: publish the bag's first scan and image again and again, stamped now, each after
  the last one's depth came back; between two frames time the model's bare forward
  (``--bare CKPT|FILE.onnx``) on the same machine and load.

``OUT.npz`` holds every ``~depth``, ``~camera_info`` and ``~preview`` received (stamps in ns,
frames, encodings, sizes, values), the levels of the ``/diagnostics`` statuses received and the
values of the last one, the stamps of the images sent, and for ``latency`` the latencies
(receipt of the depth minus the image's stamp) and the bare forward times, seconds.
"""

from __future__ import annotations

import argparse
import importlib
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from msdpn_ros.system import add_debian_fallback

#: Seconds to wait for the node to subscribe to the topics it needs.
CONNECT_TIMEOUT = 60.0
#: Seconds after the last depth for its camera info and preview to arrive.
SETTLE = 1.0


def ros1_class(msgtype: str) -> type:
    """``sensor_msgs/msg/Image`` (rosbags' name) -> the ROS 1 class ``sensor_msgs.msg.Image``."""
    package, _, name = msgtype.replace("/msg/", "/").partition("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class Recorder:
    """Everything the node publishes on ``~depth``, ``~camera_info`` and ``~preview``."""

    def __init__(self, rospy: Any, node: str) -> None:
        from sensor_msgs.msg import CameraInfo, CompressedImage, Image

        self.cond = threading.Condition()
        self.depth: list[dict[str, Any]] = []
        self.info: list[dict[str, Any]] = []
        self.preview: list[dict[str, Any]] = []
        self.diagnostics: list[dict[str, Any]] = []
        self.subscribers = [rospy.Subscriber(f"{node}/depth", Image, self._on_depth, queue_size=None),
                            rospy.Subscriber(f"{node}/camera_info", CameraInfo, self._on_info, queue_size=None),
                            rospy.Subscriber(f"{node}/preview", CompressedImage, self._on_preview, queue_size=None)]
        try:
            from diagnostic_msgs.msg import DiagnosticArray
        except ImportError:  # the node publishes none either
            return
        self.subscribers.append(rospy.Subscriber("/diagnostics", DiagnosticArray, self._on_diagnostics, queue_size=None))

    @staticmethod
    def _head(msg: Any) -> dict[str, Any]:
        return {"stamp": msg.header.stamp.to_nsec(), "frame_id": msg.header.frame_id, "received": time.time()}

    def _on_depth(self, msg: Any) -> None:
        values = np.frombuffer(msg.data, dtype=">f4" if msg.is_bigendian else "<f4")
        with self.cond:
            self.depth.append(self._head(msg) | {
                "encoding": msg.encoding, "size": (msg.height, msg.width), "step": msg.step,
                "bigendian": msg.is_bigendian, "values": values.reshape(msg.height, msg.step // 4)[:, :msg.width]})
            self.cond.notify_all()

    def _on_info(self, msg: Any) -> None:
        with self.cond:
            self.info.append(self._head(msg) | {"K": np.array(msg.K), "P": np.array(msg.P), "size": (msg.height, msg.width),
                                                "distortion_model": msg.distortion_model, "D": np.array(msg.D)})
            self.cond.notify_all()

    def _on_preview(self, msg: Any) -> None:
        img = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
        with self.cond:
            self.preview.append(self._head(msg) | {"format": msg.format,
                                                   "size": (-1, -1) if img is None else img.shape[:2]})
            self.cond.notify_all()

    def _on_diagnostics(self, msg: Any) -> None:
        with self.cond:
            for st in msg.status:
                self.diagnostics.append({"level": int.from_bytes(st.level, "little") if isinstance(st.level, bytes)
                                         else int(st.level), "values": {kv.key: kv.value for kv in st.values},
                                         "received": time.time()})
            self.cond.notify_all()

    def skipped(self) -> int:
        """The frames the node's last ``/diagnostics`` status says it skipped (0 before any)."""
        with self.cond:
            values = self.diagnostics[-1]["values"] if self.diagnostics else {}
        return sum(int(v) for k, v in values.items() if k.startswith("skipped "))

    def wait_depth(self, stamp: int, timeout: float, skipped: int | None = None) -> float | None:
        """Wait for the depth of image ``stamp`` (ns); returns when it came (``time.time()``) or
        ``None`` if it did not within ``timeout`` seconds (or a later image's came first, or
        ``/diagnostics`` counts more skipped frames than ``skipped``)."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                if skipped is not None and self.diagnostics and sum(
                        int(v) for k, v in self.diagnostics[-1]["values"].items() if k.startswith("skipped ")) > skipped:
                    return None
                for d in reversed(self.depth):
                    if d["stamp"] == stamp:
                        return d["received"]
                    if d["stamp"] > stamp:
                        return None
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.cond.wait(left)

    def arrays(self) -> dict[str, np.ndarray]:
        """What was received, as arrays for ``np.savez``."""
        out: dict[str, np.ndarray] = {}
        for name, items in (("depth", self.depth), ("info", self.info), ("preview", self.preview)):
            out[f"{name}_stamp"] = np.array([i["stamp"] for i in items], np.int64)
            out[f"{name}_frame_id"] = np.array([i["frame_id"] for i in items], str)
            out[f"{name}_size"] = np.array([i["size"] for i in items], np.int64).reshape(-1, 2)
        out["depth_encoding"] = np.array([d["encoding"] for d in self.depth], str)
        out["depth_step"] = np.array([d["step"] for d in self.depth], np.int64)
        out["depth_bigendian"] = np.array([d["bigendian"] for d in self.depth], np.int64)
        if self.depth:
            out["depth_values"] = np.stack([d["values"] for d in self.depth]).astype(np.float32)
        out["info_K"] = np.array([i["K"] for i in self.info], np.float64).reshape(-1, 9)
        out["info_P"] = np.array([i["P"] for i in self.info], np.float64).reshape(-1, 12)
        out["info_D"] = np.array([i["D"] for i in self.info], np.float64) if self.info else np.zeros((0, 5))
        out["info_distortion_model"] = np.array([i["distortion_model"] for i in self.info], str)
        out["preview_format"] = np.array([p["format"] for p in self.preview], str)
        out["diagnostics_level"] = np.array([d["level"] for d in self.diagnostics], np.int64)
        last = self.diagnostics[-1]["values"] if self.diagnostics else {}
        out["diagnostics_keys"], out["diagnostics_values"] = np.array(list(last), str), np.array(list(last.values()), str)
        return out


def read_bag(path: Path) -> list[tuple[str, str, bytes]]:
    """``(topic, msgtype, raw)`` of every message of a ROS 1 bag, in bag order."""
    from rosbags.rosbag1 import Reader

    with Reader(path) as reader:
        return [(conn.topic, conn.msgtype, raw) for conn, _, raw in reader.messages()]


def wait_for(what: str, ready: Callable[[], bool], timeout: float = CONNECT_TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not ready():
        if time.monotonic() > deadline:
            raise SystemExit(f"client: timed out waiting for {what}")
        time.sleep(0.05)


def bare_forward(weights: Path) -> Callable[[], float]:
    """The model of a checkpoint (eager, under ``inference_mode``) or of an ``.onnx`` file
    (onnxruntime, as :class:`~msdpn_bench.predict.onnx_runtime.OnnxModel` runs it for the node) alone, on
    one input of its size: a call returns its seconds."""
    import torch
    from msdpn_bench.checkpoint import restore
    from msdpn_bench.predict.onnx_runtime import OnnxModel

    if weights.suffix == ".onnx":
        model = OnnxModel(weights)
        (h, w), rgb_only = model.meta["size"], model.meta["input_method"] == "rgb"
    else:
        restored = restore(weights)
        model = restored.model
        (h, w), rgb_only = restored.config.size, restored.input_method == "rgb"
    gen = torch.Generator().manual_seed(0)
    rgb, depth = torch.rand(1, 3, h, w, generator=gen), 0.5 + 10 * torch.rand(1, 1, h, w, generator=gen)
    inputs = (rgb,) if rgb_only else (rgb, depth)

    def run() -> float:
        start = time.perf_counter()
        with torch.inference_mode():
            model(*inputs)
        return time.perf_counter() - start

    return run


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m msdpn_test_helpers.ros.client")
    parser.add_argument("mode", choices=("lockstep", "burst", "latency"))
    parser.add_argument("--bag", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--image-topic", required=True)
    parser.add_argument("--wait", action="append", default=[], help="a topic the node must subscribe to first")
    parser.add_argument("--node", default="/msdpn_ros")
    parser.add_argument("--frame-timeout", type=float, default=30.0)
    parser.add_argument("--frames", type=int, default=20, help="latency: frames timed")
    parser.add_argument("--warmup", type=int, default=3, help="latency: frames not timed")
    parser.add_argument("--bare", type=Path, default=None, help="latency: the checkpoint or .onnx to time bare")
    args = parser.parse_args()

    add_debian_fallback()
    import rospy

    rospy.init_node("msdpn_ros_test_client", anonymous=True, disable_signals=True)
    messages = read_bag(args.bag)
    recorder = Recorder(rospy, args.node)
    pubs: dict[str, Any] = {}
    for topic, msgtype, _ in messages:
        if topic not in pubs:
            pubs[topic] = rospy.Publisher(topic, ros1_class(msgtype), queue_size=10_000, latch=topic == "/tf_static")
    for topic in args.wait:
        wait_for(f"the node to subscribe to {topic}", lambda t=topic: pubs[t].get_num_connections() > 0)
    wait_for(f"{args.node}/depth", lambda: recorder.subscribers[0].get_num_connections() > 0)
    sent: list[int] = []
    latencies: list[float] = []
    bare: list[float] = []
    decoded = [(topic, ros1_class(msgtype)().deserialize(raw)) for topic, msgtype, raw in messages]
    if args.mode == "latency":
        scan_topic, scan = next((t, m) for t, m in decoded if t not in (args.image_topic, "/tf_static"))
        image = next(m for t, m in decoded if t == args.image_topic)
        forward = bare_forward(args.bare) if args.bare is not None else None
        for i in range(args.warmup + args.frames):
            if forward is not None:
                seconds = forward()
                if i >= args.warmup:
                    bare.append(seconds)
            now = rospy.Time.now()
            scan.header.stamp = image.header.stamp = now
            pubs[scan_topic].publish(scan)
            pubs[args.image_topic].publish(image)
            sent.append(now.to_nsec())
            got = recorder.wait_depth(now.to_nsec(), args.frame_timeout)
            if got is None:
                raise SystemExit(f"client: no depth for frame {i} within {args.frame_timeout} s")
            if i >= args.warmup:
                latencies.append(got - now.to_sec())
    else:
        skipped = 0
        for topic, msg in decoded:
            if topic == args.image_topic:
                if args.mode == "lockstep" and sent:  # the scan after an image may be its pair
                    recorder.wait_depth(sent[-1], args.frame_timeout, skipped)
                    skipped = recorder.skipped()
                sent.append(msg.header.stamp.to_nsec())
            pubs[topic].publish(msg)
        if sent:
            recorder.wait_depth(sent[-1], args.frame_timeout, skipped)
    done = time.time()
    time.sleep(SETTLE)
    if recorder.diagnostics:  # the counts after the last frame
        with recorder.cond:
            recorder.cond.wait_for(lambda: recorder.diagnostics[-1]["received"] > done, timeout=3 * SETTLE)
    rospy.signal_shutdown("done")
    with recorder.cond:
        arrays = recorder.arrays()
    np.savez(args.out, sent=np.array(sent, np.int64), latency=np.array(latencies), bare=np.array(bare), **arrays)


if __name__ == "__main__":
    main()
