# A 2D box: centre pose and full size (pixels).
vision_msgs/Pose2D center
float64 size_x
float64 size_y
