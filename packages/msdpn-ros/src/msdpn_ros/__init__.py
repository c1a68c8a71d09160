"""msdpn-ros: a ROS 1 node that publishes MSDPN's dense depth from a camera and a 2D laser.

Nothing is imported here: ``msdpn_ros_dist_packages.pth`` imports :mod:`msdpn_ros.system` at
every start of the interpreter, and the ROS-free parts (:mod:`~msdpn_ros.pairing`,
:mod:`~msdpn_ros.settings`, :mod:`~msdpn_ros.messages`) load without rospy.
"""
