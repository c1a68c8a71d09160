"""Dataset converters: each reads one dataset's own layout and writes an msdpn store.

``kitti``, ``kitti_dc``, ``nclt``, ``rosbag`` and ``kaist`` read the formats (``velodyne`` and
``velodyne_raw`` parts of them, :mod:`msdpn_data.ros` the bags) into
:mod:`~msdpn_data.converters.jobs`; what they share is here by role: ``matching`` (time
matching), ``sequence`` (converting one sequence), ``events``
(what that reports), ``executor`` and ``workers`` (running the sequences, here or in worker
processes) and ``summary`` (what a conversion prints). The ``msdpn-data convert`` commands are
in :mod:`msdpn_data.cli.convert`.
"""
