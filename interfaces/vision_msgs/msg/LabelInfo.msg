# The class map of a detector, with its score threshold.
std_msgs/Header header
vision_msgs/VisionClass[] class_map
float32 threshold
