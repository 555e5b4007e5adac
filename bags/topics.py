"""Topic names, message types and frame ids of the bags that ``videopose convert`` writes
(DESIGN.md, "Bag topics")."""

from __future__ import annotations

COLOR = "/camera/color/image_raw"
CAMERA_INFO = "/camera/color/camera_info"
DEPTH = "/camera/depth/image_raw"
ODOM = "/camera/odom"
GT_OBJECTS = "/ground_truth/objects"
GT_BOXES = "/ground_truth/boxes"
GT_MARKERS = "/ground_truth/markers"

TYPES = {  # in the order each frame's messages are written: camera_info and odometry before the image
    CAMERA_INFO: "sensor_msgs/msg/CameraInfo",
    ODOM: "nav_msgs/msg/Odometry",
    COLOR: "sensor_msgs/msg/Image",
    DEPTH: "sensor_msgs/msg/Image",
    GT_OBJECTS: "vision_msgs/msg/Detection3DArray",
    GT_BOXES: "vision_msgs/msg/Detection2DArray",
    GT_MARKERS: "visualization_msgs/msg/MarkerArray",
}

CAMERA_FRAME = "camera_color_optical_frame"
WORLD_FRAME = "world"
