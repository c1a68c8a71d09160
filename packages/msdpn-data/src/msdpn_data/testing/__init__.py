"""Test helpers for code built on msdpn-data (a plugin's or a user's test suite; docs/plugins.md):

- :mod:`~msdpn_data.testing.stores`: a tiny, real, geometrically consistent store (written by
  :mod:`msdpn_data.scratch`, which the runtime uses too);
- :mod:`~msdpn_data.testing.bags`: tiny real ROS bags of a known scene, written with rosbags'
  own writers, and bags around a real laser's scans;
- :mod:`~msdpn_data.testing.recorded`: a robot's recording as robots record it (compressed
  camera at 15 Hz, CameraInfo beside ``image_raw``, a real 7.5 Hz Hokuyo on another clock).

Nothing here is imported by msdpn-data itself, nor by any package's runtime code. The helpers
of this repository's own suite are its ``tests/helpers`` (``msdpn_test_helpers``, not published).
"""
