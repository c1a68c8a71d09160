"""The node's start: rospy's, and the parameters resolved and checked before the model's imports.

torch and the predictor take seconds to import (:mod:`msdpn_ros.node`), so a bad parameter is
refused first. This module imports rospy: load it after :func:`msdpn_ros.system.missing_ros`
found ROS.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import rospy
from msdpn_data.ros.topics import transported

from msdpn_ros.settings import NodeSettings, resolve


def start(flags: dict[str, Any], argv: list[str]) -> NodeSettings:
    """Register the node with the master and resolve its settings; a refusal shuts rospy down
    before it is raised.

    Args:
        flags: the command line's flags by parameter name (``None``: not given).
        argv: the whole command line, as rospy reads it (remappings, ``_name:=value`` parameters).
    """
    rospy.init_node("msdpn_ros", argv=argv)
    try:
        return on_transport(resolve(flags, lambda name: rospy.get_param("~" + name, None)))
    except BaseException:
        rospy.signal_shutdown("msdpn-ros stopped")
        raise


def on_transport(settings: NodeSettings) -> NodeSettings:
    """``settings`` with the image topic the master lists: the one given, or, where only that is
    published, its image_transport child ``/compressed`` (said in the log); the one given where
    neither is published yet (a camera that starts later)."""
    given = rospy.resolve_name(settings.image_topic)
    found, note = transported(given, "image", {topic for topic, _ in rospy.get_published_topics()})
    if note is None:
        return settings
    rospy.loginfo(f"msdpn-ros: {note}")
    return dataclasses.replace(settings, image_topic=found)
