std_msgs/Header header
vision_msgs/BoundingBox3D[] boxes
