"""image_transport's topic names, one set for ``convert rosbag``, ``predict --bag`` and the node.

A camera driver publishing through image_transport puts one stream ``X`` on several topics: the
raw ``sensor_msgs/Image`` on ``X`` itself and the compressed ``sensor_msgs/CompressedImage`` on
its children, ``X/compressed`` (JPEG or PNG) and, for depth, ``X/compressedDepth``; its
``sensor_msgs/CameraInfo`` goes beside the base topic, ``camera_info`` in ``X``'s namespace. A
robot records whichever it named (compressed, mostly: a tenth of the bytes). So a topic asked
for by its base name ``X`` (a preset's, or a flag's) is found as ``X`` or, where the recording
or the ROS master has only that, as its transport's child (:func:`transported`), and CameraInfo
is looked up beside the base topic whichever was found (:func:`camera_info_beside`).
"""

from __future__ import annotations

from collections.abc import Collection

#: The image_transport children a stream's topic may have, by role.
TRANSPORTS = {"image": ("compressed",), "depth": ("compressedDepth",)}


def base_topic(topic: str) -> str:
    """``X/compressed`` or ``X/compressedDepth`` -> ``X``; any other topic as it is."""
    head, _, last = topic.rpartition("/")
    return head if head and last in {t for ts in TRANSPORTS.values() for t in ts} else topic


def camera_info_beside(topic: str) -> str:
    """Where image_transport publishes the CameraInfo of an image topic: ``camera_info`` in the
    base topic's namespace (``/cam/image_raw`` and ``/cam/image_raw/compressed`` ->
    ``/cam/camera_info``; ``image`` -> ``camera_info``).

    Args:
        topic: the image topic, raw or compressed.
    """
    namespace, sep, _ = base_topic(topic).rpartition("/")
    return f"{namespace}/camera_info" if sep else "camera_info"


def transported(topic: str, role: str, available: Collection[str]) -> tuple[str, str | None]:
    """The topic stream ``topic`` is found on among ``available``: ``topic`` itself, else its
    image_transport child for ``role`` (``"image"``: ``/compressed``; ``"depth"``:
    ``/compressedDepth``); ``topic`` again where neither is there (the caller says so).

    Args:
        topic: the stream's topic as asked for (a preset's or a flag's).
        role: ``"image"`` or ``"depth"`` (any other role has no transports).
        available: the recording's (or the master's) topics.

    Returns:
        The topic, and a note saying which transport was taken instead of ``topic`` (``None``:
        ``topic`` itself, or nothing found).
    """
    if topic in available:
        return topic, None
    for child in TRANSPORTS.get(role, ()):
        found = f"{topic}/{child}"
        if found in available:
            return found, f"{role} topic {found}: image_transport's {child} transport of {topic}, which is not there"
    return topic, None
