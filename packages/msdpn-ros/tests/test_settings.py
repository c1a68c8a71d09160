"""The node's parameters: flags, private ROS parameters, defaults and one-line refusals."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from msdpn_ros.settings import DEFAULT_SLOP, NodeError, NodeSettings, resolve

TOPICS = {"image_topic": "/cam/image_raw", "scan_topic": "/scan"}


def params(values: dict[str, Any]):  # noqa: ANN201
    return lambda name: values.get(name)


def test_defaults() -> None:
    s = resolve({"checkpoint": Path("c.safetensors"), **TOPICS}, params({}))
    assert s == NodeSettings(checkpoint=Path("c.safetensors"), onnx=None, rig=None, image_topic="/cam/image_raw",
                             scan_topic="/scan", camera_info_topic="/cam/camera_info", slop=DEFAULT_SLOP,
                             device="cpu", preview=False, base_frame="base_link")


def test_every_parameter_as_a_private_parameter_and_flags_win() -> None:
    ros = {"onnx": "/m.onnx", "rig": "/rig.yaml", "image_topic": "/a/image", "scan_topic": "/a/scan",
           "camera_info_topic": "/a/info", "slop": 0.02, "device": "cuda:1", "preview": True, "base_frame": "/base"}
    s = resolve({}, params(ros))
    assert (s.onnx, s.rig, s.image_topic, s.scan_topic, s.camera_info_topic) == (
        Path("/m.onnx"), Path("/rig.yaml"), "/a/image", "/a/scan", "/a/info")
    assert (s.slop, s.device, s.preview, s.base_frame) == (0.02, "cuda:1", True, "base")
    s = resolve({"rig": Path("mine.yaml"), "slop": 0.005, "preview": False, "scan_topic": "/b"}, params(ros))
    assert (s.rig, s.slop, s.preview, s.scan_topic, s.image_topic) == (Path("mine.yaml"), 0.005, False, "/b", "/a/image")
    assert resolve({"slop": 0}, params(ros)).slop == 0.0  # 0 is given, not missing


@pytest.mark.parametrize(("given", "message"), [
    ({**TOPICS}, "pass --checkpoint CKPT or --onnx FILE (or _checkpoint:= / _onnx:=), exactly one"),
    ({"checkpoint": "c", "onnx": "o", **TOPICS}, "exactly one"),
    ({"checkpoint": "c", "scan_topic": "/s"}, "no image topic: pass --image-topic T or _image_topic:=T"),
    ({"checkpoint": "c", "slop": "soon", **TOPICS}, "slop must be seconds >= 0 (--slop / _slop:=), got 'soon'"),
    ({"checkpoint": "c", "slop": -0.1, **TOPICS}, "got -0.1"),
    ({"checkpoint": "c", "preview": "yes", **TOPICS}, "preview must be true or false"),
    ({"checkpoint": "c", "image_topic": "/s", "scan_topic": "/s"}, "--image-topic and --scan-topic are both /s"),
    ({"checkpoint": "c", "output_size": "full", **TOPICS},
     "output_size must be camera or model (--output-size / _output_size:=), got 'full'"),
])
def test_refusals(given: dict[str, Any], message: str) -> None:
    # as a ROS parameter (the flags' own types are checked by click)
    with pytest.raises(NodeError) as info:
        resolve({}, params(given))
    assert message in str(info.value) and "\n" not in str(info.value)


def test_depth_at_the_cameras_size_by_default() -> None:
    base = {"checkpoint": Path("c.safetensors"), **TOPICS}
    assert resolve(base, params({})).output_size == "camera"
    assert resolve(base, params({"output_size": "model"})).output_size == "model"
    assert resolve({**base, "output_size": "camera"}, params({"output_size": "model"})).output_size == "camera"


def test_max_failures_is_off_by_default_and_a_whole_number() -> None:
    base = {"checkpoint": Path("c.safetensors"), **TOPICS}
    assert resolve(base, params({})).max_failures is None
    assert resolve(base, params({"max_failures": 3})).max_failures == 3
    assert resolve(base | {"max_failures": 2}, params({"max_failures": 3})).max_failures == 2
    for bad in (0, -1, "many", True, 1.5):
        with pytest.raises(NodeError, match="max_failures must be a whole number >= 1"):
            resolve(base, params({"max_failures": bad}))
