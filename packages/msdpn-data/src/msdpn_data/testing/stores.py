"""The tiny store of the tests, ours and other packages': :mod:`msdpn_data.scratch`, which
``msdpn-bench profile --speed`` writes too, under the name tests import it by."""

from msdpn_data.scratch import LASER_TO_CAMERA_ROTATION, frame_content, make_store, rig, wall_scan

__all__ = ["LASER_TO_CAMERA_ROTATION", "frame_content", "make_store", "rig", "wall_scan"]
