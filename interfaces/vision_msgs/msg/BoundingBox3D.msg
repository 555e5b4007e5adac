# A 3D box: centre pose and full size (metres).
geometry_msgs/Pose center
geometry_msgs/Vector3 size
