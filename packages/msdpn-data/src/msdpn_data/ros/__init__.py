"""ROS, without ROS: what every ROS path of msdpn shares (``msdpn-data convert rosbag``,
``msdpn-bench predict --bag`` and the ``msdpn-ros`` node).

- :mod:`~msdpn_data.ros.messages`: messages into arrays and msdpn_core types (colour, depth,
  compressedDepth, scans, CameraInfo, transforms), an image's size checked before it is decoded,
  stamps in nanoseconds, ROS 1's and ROS 2's field names;
- :mod:`~msdpn_data.ros.topics`: image_transport's names (a stream raw or ``X/compressed``,
  its CameraInfo beside the base topic);
- :mod:`~msdpn_data.ros.bag`: reading a recording (opening it, its index, the plan, the pairing
  of images with scans, the streaming pass);
- :mod:`~msdpn_data.ros.timing`: how its streams line up in time (rates, offsets, the
  tolerance, the two clocks), in the summary's words;
- :mod:`~msdpn_data.ros.rig`: the rig's rules (a rig file checked against the frames, or
  CameraInfo and tf, gravity from the base frame).

Nothing here imports rospy; bags are read with ``rosbags``, imported where a bag is opened.
"""
