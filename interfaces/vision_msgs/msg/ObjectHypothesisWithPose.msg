# A class hypothesis with the object's pose and its covariance.
vision_msgs/ObjectHypothesis hypothesis
geometry_msgs/PoseWithCovariance pose
