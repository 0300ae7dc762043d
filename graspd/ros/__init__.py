"""``graspd ros-bridge``: the daemon as a ROS 2 node, a separate process that is a client of
the control socket (the daemon stays ROS-free). :mod:`.convert` holds the pure conversions,
:mod:`.link` the socket side, :mod:`.node` the rclpy side (needs the ``graspd[ros]`` extra or a
ROS 2 installation)."""
