# Parameters of pose_node:  ros2 run videopose_ros pose_node --ros-args --params-file pose_node.yaml
# (the node's name is pose_node; under a namespace, write /<ns>/pose_node or the /** wildcard).
/**:
  ros__parameters:
    checkpoint: ""             # empty: the shipped temporal model (videopose_ros/weights)
    device: cpu                # cpu or cuda
    backend: auto              # auto, torch, onnxruntime or openvino. auto: openvino where the CPU has AMX or AVX-512
                               # BF16, else onnxruntime (the fastest measured on each, README); torch on a GPU. The ONNX
                               # ones export the checkpoint on first use into the cache (tens of seconds, once)
    precision: auto            # auto, float32, bfloat16 (torch autocast, OpenVINO's bf16 hint) or int8 (ONNX backends);
                               # auto: bfloat16 on openvino with bf16 hardware, else float32
    threads: 0                 # inference threads; 0: the cores this process may use
    warm_up_objects: 12        # at start, one run per object count up to this on a blank frame (OpenVINO: 45 MB each); 0: none
    classes: [""]              # class names to report; [""] = all
    min_score: 0.0             # objects scoring less are not reported
    sync_tolerance_s: 0.01     # largest image / camera_info / detections stamp difference paired
    max_gap_s: 1.0             # a longer gap between frames resets the memory
    roi_growth: 0.06           # share of each box's width and height added before the network (trained on loose boxes)
    odom_extrinsic: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]  # odom child frame <- camera optical: x y z qx qy qz qw
    input_qos: sensor_data     # sensor_data (best effort) or reliable
    rectified: false           # rectified images: intrinsics from camera_info P instead of K
    use_detections: false      # ROIs from the detections topic (vision_msgs/Detection2DArray) instead of the label head
    use_depth: false           # measure each translation in the depth topic (registered: same size and stamp) + ICP
    icp_max_ms: 8.0            # use_depth: how long ICP may refine each object (a frame's together: times their number); 0: none
    fusion: static             # static: fuse each object in the world frame with the odometry; none: frame by frame
    encode_early: true         # an image's dense stage starts on arrival on its own thread, beside the previous frame's
    per_class_topics: true     # ~/pose_<class_name> (geometry_msgs/PoseStamped)
    publish_tf: true           # camera optical frame -> <class_name>_<track id> on /tf
    publish_overlay: true      # ~/overlay while someone subscribes
