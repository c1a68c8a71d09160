"""Dataset converters: each reads one dataset's own layout and writes an msdpn store.

``base`` holds what they share (jobs, time matching, resuming, the summary, error types),
``cli`` the ``msdpn-data convert`` group; ``kitti``, ``nclt`` and ``velodyne`` the formats.
"""
