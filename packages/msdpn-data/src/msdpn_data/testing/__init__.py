"""Test helpers for msdpn-data and the packages built on it (importable from any test suite).

- :mod:`~msdpn_data.testing.stores`: a tiny, real, geometrically consistent store (written by
  :mod:`msdpn_data.scratch`, which the runtime uses too);
- :mod:`~msdpn_data.testing.kitti_nclt`: KITTI and NCLT sources in their exact on-disk formats;
- :mod:`~msdpn_data.testing.sweeps`: HDL-64E sweeps that behave like real ones, and the real
  KITTI frames of the shared data folder laid out as the converter expects;
- :mod:`~msdpn_data.testing.bags`: real ROS bags written with rosbags' own writers, and bags
  around a real Hokuyo's scans;
- :mod:`~msdpn_data.testing.recorded`: a robot's recording as robots record it (compressed
  camera at 15 Hz, CameraInfo beside ``image_raw``, a real 7.5 Hz Hokuyo on another clock);
- :mod:`~msdpn_data.testing.real`: where the shared real recordings are;
- :mod:`~msdpn_data.testing.resume`: the SIGKILL-and-resume check of every converter;
- :mod:`~msdpn_data.testing.compare`: stores compared file by file, or array by array.

Nothing here is imported by msdpn-data itself, nor by any package's runtime code.
"""
