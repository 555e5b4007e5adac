<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>videopose_ros</name>
  <version>0.1.0</version>
  <description>6D pose of known objects in every frame of an RGB video with the VideoPose method
    (CNN features, depth and label decoders, ROI Align, a recurrent memory warped with the camera
    motion), with YCB-Video tools: a synthetic generator, MCAP bag conversion and replay evaluation.</description>
  <maintainer email="videopose-ros@example.com">videopose_ros developers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>vision_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip only (no rosdep keys): torch, onnx, onnxscript, onnxruntime, openvino, rosbags, mcap;
       pinned in requirements.txt, which scripts/bootstrap.sh installs -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
