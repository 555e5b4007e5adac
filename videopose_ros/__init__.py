"""VideoPose 6D object pose estimation from RGB video: the ROS-free core and the ROS 2 node."""
