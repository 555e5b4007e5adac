"""ROS messages <-> numpy / engine types, duck-typed so rclpy and rosbags messages both work.

Reading takes any message object with the right fields; building goes through a
``MessageTypes`` (``RclpyTypes()`` for the node, ``bag_types()`` for bags). Nothing here imports
rclpy at module level. Quaternion order is converted here and nowhere else.
"""
