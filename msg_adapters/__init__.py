"""ROS messages <-> numpy / engine types, duck-typed so rclpy and rosbags messages both work."""
