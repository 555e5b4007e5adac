std_msgs/Header header
vision_msgs/BoundingBox2D[] boxes
