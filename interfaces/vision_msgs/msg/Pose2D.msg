# A position and an orientation (radians) in 2D image space.
vision_msgs/Point2D position
float64 theta
