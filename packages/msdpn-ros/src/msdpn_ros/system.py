"""Debian's ROS 1 Python packages, seen from a virtual environment.

ROS 1's Python client (``rospy``, ``sensor_msgs``, ``tf2_ros``) is packaged by Debian, not by
PyPI: ``apt-get install python3-rospy ...`` puts it in ``/usr/lib/python3/dist-packages``, which
a venv does not see. ``msdpn_ros_dist_packages.pth``, installed with msdpn-ros, calls
:func:`add_debian_fallback` at every start of the venv's interpreter. Where that folder holds
``rospy``, a finder is appended to the *end* of ``sys.meta_path``: a module is looked up there
only after the venv (and everything on ``sys.path``) has failed to provide it. So the venv's
numpy, PyYAML and every other package it has always win, Debian's supply only what the venv
lacks (rospy, genpy, rospkg, tf2_py...), and ``sys.path`` stays as it was, so pip and
``importlib.metadata`` see the venv's distributions only. Where ROS is not installed nothing is
added. Only the standard library is imported here: this runs at every interpreter start.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import os
import sys
from types import ModuleType

#: Where Debian's ``python3-*`` packages are installed.
DEBIAN_DIST_PACKAGES = "/usr/lib/python3/dist-packages"
#: The command that installs what msdpn-ros needs from Debian (as root).
APT_INSTALL = "apt-get update && apt-get install -y ros-core python3-rospy python3-sensor-msgs python3-tf2-ros python3-diagnostic-msgs"
#: What the node imports from Debian.
ROS_MODULES = ("rospy", "sensor_msgs.msg", "tf2_ros")


class DistPackagesFinder(importlib.abc.MetaPathFinder):
    """Finds top-level modules in one folder; submodules follow their package's ``__path__``.

    Args:
        folder: a ``dist-packages`` folder.
    """

    def __init__(self, folder: str) -> None:
        self.folder = folder

    def find_spec(self, fullname: str, path: object = None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        """The spec of top-level module ``fullname`` in :attr:`folder`, or ``None``.

        Args:
            fullname: the module's dotted name.
            path: the parent package's ``__path__`` (``None`` for a top-level module).
            target: a module being reloaded (unused).
        """
        if path is not None:
            return None
        return importlib.machinery.PathFinder.find_spec(fullname, [self.folder])


def add_debian_fallback(folder: str = DEBIAN_DIST_PACKAGES) -> DistPackagesFinder | None:
    """Append a :class:`DistPackagesFinder` of ``folder`` to ``sys.meta_path`` if ``folder``
    holds ``rospy`` (once); returns the finder in place, or ``None`` where ROS is not installed.

    Args:
        folder: the ``dist-packages`` folder holding Debian's ``python3-rospy``.
    """
    for finder in sys.meta_path:
        if isinstance(finder, DistPackagesFinder) and finder.folder == folder:
            return finder
    if not os.path.isdir(os.path.join(folder, "rospy")):
        return None
    finder = DistPackagesFinder(folder)
    sys.meta_path.append(finder)
    return finder


def missing_ros() -> str | None:
    """``None`` when the node's ROS modules import; else one line saying why not and how to
    install them."""
    import importlib

    for name in ROS_MODULES:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            where = ("Debian's packages are installed but do not load in this Python "
                     f"{sys.version_info.major}.{sys.version_info.minor} venv (they are built for "
                     "the system's python3): make the venv with that Python"
                     if os.path.isdir(os.path.join(DEBIAN_DIST_PACKAGES, "rospy"))
                     else f"install them from Debian: {APT_INSTALL}")
            return f"ROS 1's {name} does not import ({exc}); {where}"
    return None
