"""The node's parameters: each a command-line flag and a private ROS parameter.

``msdpn-ros --rig FILE`` and ``msdpn-ros _rig:=FILE`` (or ``<param name="rig">`` in a launch
file) set the same thing; a flag wins over the parameter, the parameter over the default.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from msdpn_core.errors import MsdpnError
from msdpn_data.ros.topics import camera_info_beside

#: Pairing tolerance (seconds) by default: ``msdpn-data convert rosbag --tolerance``'s.
DEFAULT_SLOP = 0.0125


class NodeError(MsdpnError, ValueError):
    """A parameter, topic or message the node cannot use."""


@dataclass(frozen=True)
class NodeSettings:
    """What the node runs with.

    Attributes:
        checkpoint: an ``msdpn-bench train`` checkpoint (or ``onnx``).
        onnx: an ``msdpn-bench export --format onnx`` file (or ``checkpoint``).
        rig: a rig file (docs/rig-file.md); ``None``: K from CameraInfo, the laser-to-camera
            transform from ``/tf_static``.
        image_topic: ``sensor_msgs/Image`` or ``CompressedImage``.
        scan_topic: ``sensor_msgs/LaserScan``.
        camera_info_topic: ``sensor_msgs/CameraInfo``; by default ``camera_info`` beside the
            image's base topic, as image_transport publishes it
            (:func:`msdpn_data.ros.topics.camera_info_beside`).
        slop: seconds, the largest stamp difference of an image and its scan.
        device: ``"cpu"``, ``"cuda"`` (``"cuda:N"``) or ``"auto"``, as ``msdpn-bench predict``
            takes it.
        precision: ``"auto"`` (the fastest variant that agrees with fp32, timed on the first
            frames), ``"fp32"``, ``"bf16"`` or ``"int8"``, as ``msdpn-bench predict --precision``
            takes it (:mod:`msdpn_bench.predict.precision`).
        preview: publish ``~preview`` too.
        base_frame: the tf frame whose ``-z`` is down (gravity for ``ref-d``), when in tf.
        max_failures: stop after this many frames in a row fail (``None``: never; a bad message
            is skipped, and the node goes on with the next).
        output_size: ``~depth`` at the input camera's size, aligned to its image, with its
            CameraInfo (``"camera"``), or at the model's (``"model"``).
    """

    checkpoint: Path | None
    onnx: Path | None
    rig: Path | None
    image_topic: str
    scan_topic: str
    camera_info_topic: str
    slop: float = DEFAULT_SLOP
    device: str = "cpu"
    precision: str = "auto"
    preview: bool = False
    base_frame: str = "base_link"
    max_failures: int | None = None
    output_size: str = "camera"


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def resolve(flags: Mapping[str, Any], param: Callable[[str], Any]) -> NodeSettings:
    """The settings from the flags given (``None``: not given) and the private parameters.

    Args:
        flags: flag values by parameter name; ``None`` where the flag was not given.
        param: the private ROS parameter of a name, ``None`` where it is not set.
    """
    names = [f.name for f in fields(NodeSettings)]
    raw = {n: flags.get(n) if flags.get(n) is not None else param(n) for n in names}
    if (raw["checkpoint"] is None) == (raw["onnx"] is None):
        raise NodeError("pass --checkpoint CKPT or --onnx FILE (or _checkpoint:= / _onnx:=), exactly one")
    for name in ("image_topic", "scan_topic"):
        if not raw[name]:
            raise NodeError(f"no {name.replace('_', ' ')}: pass {_flag(name)} T or _{name}:=T")
    if raw["image_topic"] == raw["scan_topic"]:
        raise NodeError(f"--image-topic and --scan-topic are both {raw['image_topic']}")
    out: dict[str, Any] = {
        "image_topic": str(raw["image_topic"]), "scan_topic": str(raw["scan_topic"]),
        "camera_info_topic": str(raw["camera_info_topic"] or camera_info_beside(str(raw["image_topic"]))),
    }
    for name in ("checkpoint", "onnx", "rig"):
        out[name] = Path(str(raw[name])) if raw[name] is not None else None
    if raw["slop"] is not None:
        try:
            out["slop"] = float(raw["slop"])
        except (TypeError, ValueError):
            out["slop"] = -1.0
        if not out["slop"] >= 0:
            raise NodeError(f"slop must be seconds >= 0 (--slop / _slop:=), got {raw['slop']!r}")
    if raw["device"] is not None:  # load_predictor says which it does not know
        out["device"] = str(raw["device"])
    if raw["precision"] is not None:  # and which precision
        out["precision"] = str(raw["precision"])
    if raw["preview"] is not None:
        if not isinstance(raw["preview"], bool):
            raise NodeError(f"preview must be true or false (--preview / _preview:=), got {raw['preview']!r}")
        out["preview"] = raw["preview"]
    if raw["base_frame"] is not None:
        out["base_frame"] = str(raw["base_frame"]).lstrip("/")
    if raw["max_failures"] is not None:
        text = str(raw["max_failures"])
        if isinstance(raw["max_failures"], bool) or not text.isdigit() or int(text) < 1:
            raise NodeError(f"max_failures must be a whole number >= 1 (--max-failures / _max_failures:=), "
                            f"got {raw['max_failures']!r}")
        out["max_failures"] = int(text)
    if raw["output_size"] is not None:
        from msdpn_bench.predict.frames import OUTPUT_SIZES

        if raw["output_size"] not in OUTPUT_SIZES:
            raise NodeError(f"output_size must be {' or '.join(OUTPUT_SIZES)} (--output-size / _output_size:=), "
                            f"got {raw['output_size']!r}")
        out["output_size"] = str(raw["output_size"])
    return NodeSettings(**out)
